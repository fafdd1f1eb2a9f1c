//! `shared::conv` against PyTorch: the outputs and the gradients (weight, bias,
//! input) of `torch.nn.functional.conv2d` for the MinAtar DQN's layer and the Nature
//! DQN's three, at strides 1, 2 and 4 and batches 1, 2 and 32
//! (`tests/fixtures/conv_torch.{json,bin}`, made by `scripts/make_conv_fixture.py`).
//! The inputs are not stored: both sides make them from the same formula.

use shared::conv::{Conv2d, ConvWorkspace};

/// `n` values in [-1, 1), as `scripts/make_conv_fixture.py`'s `value(n, salt)`.
fn value(n: usize, salt: u64) -> Vec<f32> {
    (0..n as u64)
        .map(|i| ((i * 2_654_435_761 + salt * 40_503) % 2_003) as f64 / 1001.5 - 1.0)
        .map(|v| v as f32)
        .collect()
}

/// The fixture's arrays, float32 little-endian.
fn floats() -> Vec<f32> {
    let bytes = include_bytes!("../../tests/fixtures/conv_torch.bin");
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

/// A JSON array of sizes.
fn usizes(v: &serde_json::Value) -> Vec<usize> {
    v.as_array().expect("an array").iter().map(|v| v.as_u64().expect("a size") as usize).collect()
}

/// Every value of `got` within 1e-5 of `want`, relative to the array's largest value
/// (sums of hundreds of products in another order differ in their last bits).
fn assert_close(name: &str, what: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{name} {what}: length");
    let scale = want.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= 1e-5 * scale, "{name} {what}[{i}]: {g} vs PyTorch {w} (scale {scale})");
    }
}

/// Every case's outputs, loss and gradients: `forward` then `backward` of the loss
/// sum(out · upstream), as the fixture's script ran them in PyTorch.
#[test]
fn outputs_and_gradients_match_pytorch() {
    let index: serde_json::Value =
        serde_json::from_str(include_str!("../../tests/fixtures/conv_torch.json")).expect("fixture index");
    let data = floats();
    let cases = index["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 6);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let num = |k: &str| case[k].as_u64().unwrap() as usize;
        let shape = usizes(&case["shape"]);
        let (filters, kernel, stride, batch) = (num("filters"), num("kernel"), num("stride"), num("batch"));
        let conv = Conv2d::new([shape[0], shape[1], shape[2]], filters, kernel, stride).unwrap();
        assert_eq!(conv.output_shape().to_vec(), usizes(&case["output_shape"]), "{name}");
        let array = |k: &str| {
            let a = &case["arrays"][k];
            let (at, n) = (a[0].as_u64().unwrap() as usize, a[1].as_u64().unwrap() as usize);
            &data[at..at + n]
        };
        let patch = conv.patch();
        let scale = (1.0 / (patch as f64).sqrt()) as f32;
        let mut params: Vec<f32> = value(filters * patch, 1).into_iter().map(|v| v * scale).collect();
        params.extend(value(filters, 2).into_iter().map(|v| v * 0.1f32));
        let input = value(batch * conv.input_len(), 3);
        let upstream = value(batch * conv.output_len(), 4);
        let mut ws = ConvWorkspace::default();
        let mut out = vec![0.0; batch * conv.output_len()];
        conv.forward(&params, &input, batch, false, &mut ws, &mut out);
        assert_close(name, "out", &out, array("out"));
        // PyTorch sums the loss in f32: within 1e-5 of the terms' magnitude.
        let terms: Vec<f64> = out.iter().zip(&upstream).map(|(o, u)| f64::from(*o) * f64::from(*u)).collect();
        let (loss, magnitude) = (terms.iter().sum::<f64>(), terms.iter().map(|t| t.abs()).sum::<f64>());
        let torch_loss = case["loss"].as_f64().unwrap();
        assert!((loss - torch_loss).abs() <= 1e-5 * magnitude, "{name} loss: {loss} vs PyTorch {torch_loss}");
        let mut grad = vec![0.0; conv.num_params()];
        let mut d_input = vec![0.0; input.len()];
        conv.backward(&params, &upstream, &mut ws, &mut grad, Some(&mut d_input));
        let (d_w, d_b) = grad.split_at(filters * patch);
        assert_close(name, "d_weight", d_w, array("d_weight"));
        assert_close(name, "d_bias", d_b, array("d_bias"));
        assert_close(name, "d_input", &d_input, array("d_input"));
    }
}
