//! Non-finite numbers in result files that are read back (campaign shards): JSON has no
//! infinity, and `serde_json` writes `f64::INFINITY` as `null`, which it then refuses to read as
//! an `f64` — a diverged run (its metric ∞ by definition) would make its shard unmergeable. These
//! `#[serde(with = …)]` modules write a finite value as a number and a non-finite one as the
//! string `"inf"`, `"-inf"` or `"nan"`, and read back either form (and `null` as NaN, what files
//! of older versions hold).

use serde::{Deserialize, Deserializer, Serialize, Serializer};

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum Repr {
    Number(f64),
    Word(String),
    Null(()),
}

fn to_repr(v: f64) -> Repr {
    if v.is_finite() {
        Repr::Number(v)
    } else if v.is_nan() {
        Repr::Word("nan".into())
    } else if v > 0.0 {
        Repr::Word("inf".into())
    } else {
        Repr::Word("-inf".into())
    }
}

fn from_repr<E: serde::de::Error>(r: Repr) -> Result<f64, E> {
    match r {
        Repr::Number(v) => Ok(v),
        Repr::Null(()) => Ok(f64::NAN),
        Repr::Word(w) => match w.as_str() {
            "inf" => Ok(f64::INFINITY),
            "-inf" => Ok(f64::NEG_INFINITY),
            "nan" => Ok(f64::NAN),
            other => Err(E::custom(format!(
                "'{other}' is not a number (expected a number, \"inf\", \"-inf\" or \"nan\")"
            ))),
        },
    }
}

/// One `f64` field.
///
/// # Errors
/// As the serializer.
pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    to_repr(*v).serialize(s)
}

/// One `f64` field.
///
/// # Errors
/// A value that is neither a number nor one of the words.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    from_repr(Repr::deserialize(d)?)
}

/// A `BTreeMap<String, f64>` field.
pub mod map {
    use super::{from_repr, to_repr, Repr};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use std::collections::BTreeMap;

    /// # Errors
    /// As the serializer.
    pub fn serialize<S: Serializer>(m: &BTreeMap<String, f64>, s: S) -> Result<S::Ok, S::Error> {
        m.iter()
            .map(|(k, &v)| (k, to_repr(v)))
            .collect::<BTreeMap<_, _>>()
            .serialize(s)
    }

    /// # Errors
    /// A value that is neither a number nor one of the words.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
        BTreeMap::<String, Repr>::deserialize(d)?
            .into_iter()
            .map(|(k, r)| from_repr(r).map(|v| (k, v)))
            .collect()
    }
}

/// Pretty JSON of any record the pipeline writes or prints.
///
/// # Errors
/// [`crate::Error::Failed`] when serialisation fails (a non-string map key, say).
pub fn to_json<T: Serialize>(v: &T) -> Result<String, crate::Error> {
    serde_json::to_string_pretty(v)
        .map_err(|e| crate::Error::Failed(format!("cannot serialise the result: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[derive(Serialize, Deserialize, Debug)]
    struct One {
        #[serde(with = "super")]
        v: f64,
        #[serde(with = "super::map")]
        m: BTreeMap<String, f64>,
    }

    #[test]
    fn every_f64_survives_the_round_trip_through_json() {
        for v in [
            0.0,
            -1.5e-300,
            3.25,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            let one = One {
                v,
                m: [("a".to_string(), v), ("b".to_string(), 1.0)].into(),
            };
            let text = serde_json::to_string(&one).unwrap();
            let back: One = serde_json::from_str(&text).unwrap();
            assert_eq!(back.v.to_bits(), v.to_bits(), "{text}");
            assert_eq!(back.m["a"].to_bits(), v.to_bits(), "{text}");
        }
        let text = serde_json::to_string(&One {
            v: f64::NAN,
            m: BTreeMap::new(),
        })
        .unwrap();
        assert_eq!(text, r#"{"v":"nan","m":{}}"#);
        assert!(serde_json::from_str::<One>(&text).unwrap().v.is_nan());
        // what serde_json itself writes for a non-finite value, read as NaN (older files)
        assert!(serde_json::from_str::<One>(r#"{"v":null,"m":{}}"#)
            .unwrap()
            .v
            .is_nan());
        let bad = serde_json::from_str::<One>(r#"{"v":"big","m":{}}"#).unwrap_err();
        assert!(bad.to_string().contains("'big' is not a number"), "{bad}");
    }
}
