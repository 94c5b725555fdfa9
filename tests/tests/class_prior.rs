//! `[eval] prediction_classes = "speed_prior"` through `evaluate_dataset` on the tiny synthetic
//! set: the class prior is fitted on the train split (never on the evaluated one), reported in
//! the notes and `results.json`, and only re-ranks each class — the candidates per class and the
//! class-agnostic row stay those of `every_class`.

use evaluator::runner::evaluate_dataset;

fn baseline_on_val(prediction_classes: &str) -> evaluator::Results {
    let tmp = tempfile::tempdir().expect("tempdir");
    let f = e2e_tests::eval_fixture(
        tmp.path(),
        &[("eval", "prediction_classes", prediction_classes.into())],
    )
    .expect("tiny dataset and config");
    evaluate_dataset(
        &f.db,
        &["synth-0004".to_owned()],
        &f.eval,
        f.run_settings(),
        None,
        |_, _| {},
    )
    .expect("evaluation")
}

#[test]
fn speed_prior_is_fitted_on_train_and_only_reranks_the_classes() {
    let every = baseline_on_val("every_class");
    let speed = baseline_on_val("speed_prior");
    assert!(every.class_prior.is_none());
    let prior = speed.class_prior.as_ref().expect("a fitted class prior");
    assert_eq!(prior.split, "train");
    let names: Vec<&str> = prior.classes.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["car", "truck", "bicycle", "motorcycle", "adult"]);
    assert!(
        prior.classes[0].count > 0 && prior.classes[4].count > 0,
        "the train scenes have moving cars and walking adults: {prior:?}"
    );
    assert!(
        prior.classes[0].mean_ln_speed > prior.classes[4].mean_ln_speed,
        "cars are faster than adults: {prior:?}"
    );
    assert!(speed.notes.iter().any(|n| n.contains(
        "class prior p(class | speed), fitted on the dynamic annotations of split \"train\""
    )));
    let (e, s) = (&every.methods[0].detection, &speed.methods[0].detection);
    assert!(
        e.classes.iter().map(|c| c.n_pred).sum::<usize>() > 0,
        "no objects"
    );
    for (a, b) in e.classes.iter().zip(&s.classes) {
        assert_eq!(
            (a.n_gt, a.n_pred, a.tp, a.recall),
            (b.n_gt, b.n_pred, b.tp, b.recall),
            "{}: the candidates must not change",
            a.name
        );
    }
    assert_eq!(e.all_dynamic, s.all_dynamic);
    // The grid is untouched by the class score.
    assert_eq!(every.methods[0].confusion, speed.methods[0].confusion);
}
