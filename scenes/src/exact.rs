//! Fixed-length arrays that refuse extra elements.
//!
//! serde reads a `[f64; 3]` by taking three elements of a TOML array and ignores any
//! more, so `size_m = [14, 0.2, 3, 99]` would load as a 14 × 0.2 × 3 box with the typo
//! unnoticed. Fields with a fixed length use these with `#[serde(deserialize_with)]`.

use serde::Deserialize;
use serde::de::{Deserializer, Error, SeqAccess, Visitor};

struct Exact<T, const N: usize>(std::marker::PhantomData<T>);

impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Visitor<'de> for Exact<T, N> {
    type Value = [T; N];

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "an array of exactly {N} numbers")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut out = [T::default(); N];
        for (i, slot) in out.iter_mut().enumerate() {
            *slot = seq
                .next_element()?
                .ok_or_else(|| A::Error::invalid_length(i, &self))?;
        }
        let mut extra = 0;
        while seq.next_element::<serde::de::IgnoredAny>()?.is_some() {
            extra += 1;
        }
        if extra > 0 {
            return Err(A::Error::invalid_length(N + extra, &self));
        }
        Ok(out)
    }
}

/// `[T; N]`, exactly N elements.
pub fn array<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de> + Copy + Default,
{
    d.deserialize_seq(Exact::<T, N>(std::marker::PhantomData))
}

/// `Option<[T; N]>`, exactly N elements when present.
pub fn option_array<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de> + Copy + Default,
{
    array::<D, T, N>(d).map(Some)
}

/// `Vec<[f64; N]>`, each element exactly N numbers.
pub fn vec_of_arrays<'de, D: Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<Vec<[f64; N]>, D::Error> {
    struct Each<const N: usize>;
    impl<'de, const N: usize> Visitor<'de> for Each<N> {
        type Value = Vec<[f64; N]>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "an array of arrays of exactly {N} numbers")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut out = Vec::new();
            while let Some(Item(v)) = seq.next_element::<Item<N>>()? {
                out.push(v);
            }
            Ok(out)
        }
    }
    struct Item<const N: usize>([f64; N]);
    impl<'de, const N: usize> serde::Deserialize<'de> for Item<N> {
        fn deserialize<D2: Deserializer<'de>>(d: D2) -> Result<Self, D2::Error> {
            array::<D2, f64, N>(d).map(Item)
        }
    }
    d.deserialize_seq(Each::<N>)
}

#[cfg(test)]
mod tests {
    #[derive(serde::Deserialize, Debug)]
    struct T {
        #[serde(deserialize_with = "super::array")]
        size_m: [f64; 3],
        #[serde(default, deserialize_with = "super::option_array")]
        tile_m: Option<[f64; 2]>,
        #[serde(default, deserialize_with = "super::vec_of_arrays")]
        waypoints_m: Vec<[f64; 2]>,
    }

    fn parse(text: &str) -> Result<T, String> {
        toml::from_str(text).map_err(|e| e.message().to_string())
    }

    #[test]
    fn exactly_n_elements_or_an_error_saying_how_many() {
        let t =
            parse("size_m = [1, 2, 3]\ntile_m = [1, 1]\nwaypoints_m = [[0, 0], [1, 2]]").unwrap();
        assert_eq!(t.size_m, [1.0, 2.0, 3.0]);
        assert_eq!(t.tile_m, Some([1.0, 1.0]));
        assert_eq!(t.waypoints_m, [[0.0, 0.0], [1.0, 2.0]]);
        assert!(parse("size_m = [1, 2, 3]").unwrap().tile_m.is_none());
        let e = parse("size_m = [14, 0.2, 3, 99]").unwrap_err();
        assert!(
            e.contains("invalid length 4") && e.contains("exactly 3"),
            "{e}"
        );
        assert!(
            parse("size_m = [1, 2]")
                .unwrap_err()
                .contains("invalid length 2")
        );
        assert!(parse("size_m = [1, 2, 3]\ntile_m = [1, 1, 1]").is_err());
        let e = parse("size_m = [1, 2, 3]\nwaypoints_m = [[0, 0, \"x\"], [1, 2]]").unwrap_err();
        assert!(e.contains("exactly 2"), "{e}");
    }
}
