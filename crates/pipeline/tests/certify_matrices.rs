//! `design::certify_matrices`: the certificate of parts designed on raw matrices refuses a model
//! without the matrices it needs and parts that do not fit the model, naming them.

use nalgebra::DMatrix;
use pipeline::design::certify_matrices;
use pipeline::matrices::model_file::ModelFile;
use synth::descriptor::Plant;
use synth::observer::{design_observer, ObserverOptions, ObserverStructure};

#[test]
fn missing_matrices_and_misfit_gains_are_input_errors_naming_them() {
    let a = vec![
        DMatrix::from_row_slice(2, 2, &[-3.0, -1.0, 1.0, -2.5]),
        DMatrix::from_row_slice(2, 2, &[-0.6, -1.0, 0.7, -0.5]),
    ];
    let b = vec![DMatrix::from_row_slice(2, 1, &[0.3, 3.5]); 2];
    let c = DMatrix::identity(2, 2);
    let bd = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let df = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
    let plant = Plant::new(
        a.clone(),
        b.clone(),
        c.clone(),
        bd.clone(),
        df.clone(),
        None,
    )
    .unwrap();
    let opts = ObserverOptions {
        structure: ObserverStructure::Injection,
        disk: None,
        ..Default::default()
    };
    let observer = design_observer(&plant, &opts).unwrap();
    let good_k = vec![DMatrix::zeros(1, 2); 2];
    let no_df = ModelFile::new(
        "m",
        a.clone(),
        Some(b.clone()),
        Some(c.clone()),
        Some(bd.clone()),
        None,
        None,
    )
    .unwrap();
    let e = certify_matrices(&no_df, "m", &observer, &good_k, 1e-7).unwrap_err();
    assert!(
        e.is_bad_input() && e.to_string().contains("needs Df"),
        "{e}"
    );
    let full = ModelFile::new("m", a, Some(b), Some(c), Some(bd), None, Some(df)).unwrap();
    let bad_k = vec![DMatrix::zeros(1, 3); 2];
    let e = certify_matrices(&full, "m", &observer, &bad_k, 1e-7).unwrap_err();
    assert!(
        e.is_bad_input()
            && e.to_string()
                .contains("controller.K[0] is 1×3, expected 1×2"),
        "{e}"
    );
    // the zero gain on this stable plant certifies
    let cert = certify_matrices(&full, "m", &observer, &good_k, 1e-7).unwrap();
    assert!(cert.verified, "{cert:?}");
}
