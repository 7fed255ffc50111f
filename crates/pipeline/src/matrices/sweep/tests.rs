use super::*;

fn err(r: Result<impl std::fmt::Debug, Error>) -> String {
    match r {
        Err(e @ Error::Input(_)) => e.to_string(),
        other => panic!("expected an input error, got {other:?}"),
    }
}

#[test]
fn ranges_count_their_points_including_the_stop() {
    let a = parse_param("a=2:0.5:9").unwrap();
    assert_eq!((a.name.as_str(), a.count), ("a", 15));
    assert_eq!(a.value(14), 9.0);
    assert_eq!(parse_param("b=0:0.5:20").unwrap().count, 41);
    // 0.1 steps do not lose the last point to rounding
    assert_eq!(parse_param("x=0:0.1:1").unwrap().count, 11);
    // a downward range
    let d = parse_param("d=3:-1:1").unwrap();
    assert_eq!((d.count, d.value(2)), (3, 1.0));
    assert_eq!(parse_param("one=5:1:5").unwrap().count, 1);
}

#[test]
fn bad_ranges_say_what_is_wrong() {
    assert!(err(parse_param("a2:0.5:9")).contains("expected NAME=START:STEP:STOP"));
    assert!(err(parse_param("a=2:9")).contains("got 2 part(s)"));
    assert!(err(parse_param("a=2:x:9")).contains("STEP 'x' is not a number"));
    assert!(err(parse_param("a=2:0:9")).contains("must not be 0"));
    assert!(err(parse_param("a=9:0.5:2")).contains("empty range"));
    assert!(err(parse_param("a=0:1:inf")).contains("not finite"));
    assert!(err(parse_param("2a=0:1:2")).contains("not a name"));
    assert!(err(parse_param("sin=0:1:2")).contains("function, constant or operator"));
    assert!(err(parse_param("e=0:1:2")).contains("function, constant or operator"));
    assert!(err(parse_param("a=0:1e-9:1")).contains("more than 1000000"));
    let a = parse_param("a=0:1:999").unwrap();
    let b = parse_param("b=0:1:1000").unwrap();
    assert!(err(grid_size(&[a.clone(), b])).contains("more than 1000000 points (a 1000 × b 1001)"));
    assert!(err(grid_size(&[])).contains("empty grid"));
    assert!(err(grid_size(&[a.clone(), a])).contains("given twice"));
}

#[test]
fn grid_points_run_the_last_parameter_fastest() {
    let p = [
        parse_param("a=0:1:2").unwrap(),
        parse_param("b=10:5:15").unwrap(),
    ];
    let all: Vec<Vec<f64>> = (0..grid_size(&p).unwrap()).map(|i| point(&p, i)).collect();
    assert_eq!(all.len(), 6);
    assert_eq!(all[0], vec![0.0, 10.0]);
    assert_eq!(all[1], vec![0.0, 15.0]);
    assert_eq!(all[5], vec![2.0, 15.0]);
}

#[test]
fn conditions_parse_and_a_fuzzy_lyapunov_function_needs_its_bound() {
    assert_eq!(
        parse_condition("tuan").unwrap(),
        Condition::Quadratic(Relaxation::Tuan)
    );
    assert_eq!(
        parse_condition("fuzzy-lyapunov:0.5:polya:3").unwrap(),
        Condition::FuzzyLyapunov {
            phi: 0.5,
            relaxation: Relaxation::Polya(3)
        }
    );
    assert_eq!(
        parse_condition("fuzzy-lyapunov:2").unwrap(),
        Condition::FuzzyLyapunov {
            phi: 2.0,
            relaxation: FUZZY_DEFAULT_RELAXATION
        }
    );
    assert!(err(parse_condition("fuzzy-lyapunov")).contains("needs the bound"));
    assert!(err(parse_condition("fuzzy-lyapunov:")).contains("needs the bound"));
    assert!(err(parse_condition("fuzzy-lyapunov:-1")).contains("≥ 0"));
    assert!(err(parse_condition("fuzzy-lyapunov:x")).contains("not a number"));
    assert!(err(parse_condition("fuzzy-lyapunov:1:bogus")).contains("expected all-pairs"));
    assert!(err(parse_condition("fang")).contains("fuzzy-lyapunov:PHI"));
    // the name parses back to the same condition
    for s in ["liu-zhang", "polya:4", "fuzzy-lyapunov:0.25:tuan"] {
        let c = parse_condition(s).unwrap();
        assert_eq!(parse_condition(&c.name()).unwrap(), c);
    }
    assert!(parse_condition("fuzzy-lyapunov:1")
        .unwrap()
        .class()
        .contains("≤ 1 1/s"));
}

#[test]
fn templates_evaluate_expressions_and_name_bad_ones() {
    let p = [
        parse_param("a=2:1:3").unwrap(),
        parse_param("b=0:1:1").unwrap(),
    ];
    let t = Template::parse(
        "t.json",
        r#"{"A": [[["-a", 1], [0, "-2*b - 1"]]], "B": [[[1], ["sqrt(a^2) - a + 1"]]]}"#,
        &p,
    )
    .unwrap();
    let m = t.instantiate(&[3.0, 1.0]).unwrap();
    assert_eq!(m.a[0][(0, 0)], -3.0);
    assert_eq!(m.a[0][(1, 1)], -3.0);
    assert_eq!(m.b.unwrap()[0][(1, 0)], 1.0);
    let e = err(Template::parse("t.json", r#"{"A": [[["-c"]]]}"#, &p));
    assert!(
        e.contains("t.json: A[0][0][0]") && e.contains("unknown parameter 'c'"),
        "{e}"
    );
    let e = err(Template::parse("t.json", r#"{"A": [[["1e-3*a"]]]}"#, &p));
    assert!(e.contains("no exponent notation"), "{e}");
    let e = err(Template::parse("t.json", r#"{"A": [[["a;"]]]}"#, &p));
    assert!(e.contains("character ';'"), "{e}");
    // a model the reader refuses at one point names the point
    let t = Template::parse("t.json", r#"{"A": [[["1/(a-2)"]]]}"#, &p).unwrap();
    let e = err(t.instantiate(&[2.0, 0.0]));
    assert!(
        e.contains("t.json at a = 2, b = 0") && e.contains("not finite"),
        "{e}"
    );
    let e = err(Template::parse("t.json", r#"{"A": [[[1]]], "X": 1}"#, &p)
        .unwrap()
        .instantiate(&[2.0, 0.0]));
    assert!(e.contains("unknown key 'X'"), "{e}");
}
