//! The JSON layer of the I-24 import: lenient field types (a wrong type becomes a value
//! describing it, never a parse error) and the streaming visitor over the top-level array.

use serde::Deserialize;
use serde::de::{self, DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use std::fmt;

/// What a JSON value was, for messages.
pub(super) type Found = &'static str;

#[derive(Debug, Default)]
pub(super) enum Field<T> {
    #[default]
    Missing,
    Wrong(Found),
    Ok(T),
}

/// Drains a map or sequence that is not wanted.
pub(super) fn drain_map<'de, A: MapAccess<'de>>(mut m: A) -> Result<(), A::Error> {
    while m.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
    Ok(())
}
pub(super) fn drain_seq<'de, A: SeqAccess<'de>>(mut s: A) -> Result<(), A::Error> {
    while s.next_element::<IgnoredAny>()?.is_some() {}
    Ok(())
}

/// A number, `null` (a missing value, NaN) or something else (`None`).
pub(super) struct LenientNum(pub(super) Option<f64>);

impl<'de> Deserialize<'de> for LenientNum {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = LenientNum;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number")
            }
            fn visit_f64<E>(self, v: f64) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(v)))
            }
            fn visit_i64<E>(self, v: i64) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(v as f64)))
            }
            fn visit_u64<E>(self, v: u64) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(v as f64)))
            }
            fn visit_unit<E>(self) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(f64::NAN)))
            }
            fn visit_none<E>(self) -> Result<LenientNum, E> {
                Ok(LenientNum(Some(f64::NAN)))
            }
            fn visit_bool<E>(self, _: bool) -> Result<LenientNum, E> {
                Ok(LenientNum(None))
            }
            fn visit_str<E>(self, _: &str) -> Result<LenientNum, E> {
                Ok(LenientNum(None))
            }
            fn visit_map<A: MapAccess<'de>>(self, m: A) -> Result<LenientNum, A::Error> {
                drain_map(m)?;
                Ok(LenientNum(None))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, s: A) -> Result<LenientNum, A::Error> {
                drain_seq(s)?;
                Ok(LenientNum(None))
            }
        }
        d.deserialize_any(V)
    }
}

/// A number or an array of numbers.
pub(super) enum NumOrList {
    Scalar(f64),
    List(Vec<f64>),
}

/// Reads any JSON value as a [`Field`] of numbers: a scalar, an array, or a description of
/// what was found instead.
pub(super) struct NumField {
    allow_scalar: bool,
}

impl<'de> DeserializeSeed<'de> for NumField {
    type Value = Field<NumOrList>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        struct V(bool);
        impl<'de> Visitor<'de> for V {
            type Value = Field<NumOrList>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or an array of numbers")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Self::Value, E> {
                Ok(if self.0 {
                    Field::Ok(NumOrList::Scalar(v))
                } else {
                    Field::Wrong("a number")
                })
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
                self.visit_f64(v as f64)
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
                self.visit_f64(v as f64)
            }
            fn visit_unit<E>(self) -> Result<Self::Value, E> {
                Ok(Field::Wrong("null"))
            }
            fn visit_none<E>(self) -> Result<Self::Value, E> {
                Ok(Field::Wrong("null"))
            }
            fn visit_bool<E>(self, _: bool) -> Result<Self::Value, E> {
                Ok(Field::Wrong("a boolean"))
            }
            fn visit_str<E>(self, _: &str) -> Result<Self::Value, E> {
                Ok(Field::Wrong("a string"))
            }
            fn visit_map<A: MapAccess<'de>>(self, m: A) -> Result<Self::Value, A::Error> {
                drain_map(m)?;
                Ok(Field::Wrong("an object"))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut s: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::with_capacity(s.size_hint().unwrap_or(256));
                let mut wrong = false;
                while let Some(LenientNum(v)) = s.next_element()? {
                    match v {
                        Some(v) => out.push(v),
                        None => wrong = true,
                    }
                }
                Ok(if wrong {
                    Field::Wrong("an array with non-number elements")
                } else {
                    Field::Ok(NumOrList::List(out))
                })
            }
        }
        d.deserialize_any(V(self.allow_scalar))
    }
}

/// `_id`: a string, `{"$oid": "..."}` or a number.
pub(super) struct IdField;

impl<'de> DeserializeSeed<'de> for IdField {
    type Value = Option<String>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Option<String>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an id")
            }
            fn visit_str<E>(self, v: &str) -> Result<Self::Value, E> {
                Ok(Some(v.to_string()))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Self::Value, E> {
                Ok(Some(v.to_string()))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Self::Value, E> {
                Ok(Some(v.to_string()))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Self::Value, E> {
                Ok(Some(v.to_string()))
            }
            fn visit_bool<E>(self, _: bool) -> Result<Self::Value, E> {
                Ok(None)
            }
            fn visit_unit<E>(self) -> Result<Self::Value, E> {
                Ok(None)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, s: A) -> Result<Self::Value, A::Error> {
                drain_seq(s)?;
                Ok(None)
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Self::Value, A::Error> {
                let mut id = None;
                while let Some(k) = m.next_key::<String>()? {
                    if k == "$oid" {
                        id = m.next_value_seed(IdField)?;
                    } else {
                        m.next_value::<IgnoredAny>()?;
                    }
                }
                Ok(id)
            }
        }
        d.deserialize_any(V)
    }
}

/// One array element as read.
#[derive(Default)]
pub(super) struct RawTrajectory {
    pub(super) id: Option<String>,
    pub(super) timestamp: Field<NumOrList>,
    pub(super) x: Field<NumOrList>,
    pub(super) y: Field<NumOrList>,
    pub(super) length: Field<NumOrList>,
    pub(super) width: Field<NumOrList>,
    pub(super) height: Field<NumOrList>,
    pub(super) direction: Field<NumOrList>,
}

/// An element: a trajectory object, or what was found instead.
pub(super) enum Element {
    Trajectory(Box<RawTrajectory>),
    NotObject(Found),
}

impl<'de> Deserialize<'de> for Element {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Element;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a trajectory object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Element, A::Error> {
                let mut t = RawTrajectory::default();
                let nums = |allow_scalar| NumField { allow_scalar };
                while let Some(k) = m.next_key::<String>()? {
                    match k.as_str() {
                        "_id" => t.id = m.next_value_seed(IdField)?,
                        "timestamp" => t.timestamp = m.next_value_seed(nums(false))?,
                        "x_position" => t.x = m.next_value_seed(nums(false))?,
                        "y_position" => t.y = m.next_value_seed(nums(false))?,
                        "length" => t.length = m.next_value_seed(nums(true))?,
                        "width" => t.width = m.next_value_seed(nums(true))?,
                        "height" => t.height = m.next_value_seed(nums(true))?,
                        "direction" => t.direction = m.next_value_seed(nums(true))?,
                        _ => {
                            m.next_value::<IgnoredAny>()?;
                        }
                    }
                }
                Ok(Element::Trajectory(Box::new(t)))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, s: A) -> Result<Element, A::Error> {
                drain_seq(s)?;
                Ok(Element::NotObject("an array"))
            }
            fn visit_str<E>(self, _: &str) -> Result<Element, E> {
                Ok(Element::NotObject("a string"))
            }
            fn visit_f64<E>(self, _: f64) -> Result<Element, E> {
                Ok(Element::NotObject("a number"))
            }
            fn visit_i64<E>(self, _: i64) -> Result<Element, E> {
                Ok(Element::NotObject("a number"))
            }
            fn visit_u64<E>(self, _: u64) -> Result<Element, E> {
                Ok(Element::NotObject("a number"))
            }
            fn visit_bool<E>(self, _: bool) -> Result<Element, E> {
                Ok(Element::NotObject("a boolean"))
            }
            fn visit_unit<E>(self) -> Result<Element, E> {
                Ok(Element::NotObject("null"))
            }
        }
        d.deserialize_any(V)
    }
}

/// Calls `each` with every element of the top-level array, counting them in `count`.
pub(super) struct TopLevel<'a, F> {
    pub(super) each: &'a mut F,
    pub(super) count: &'a mut usize,
}

impl<'de, F: FnMut(usize, Element)> Visitor<'de> for TopLevel<'_, F> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON array of trajectory objects")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut s: A) -> Result<(), A::Error> {
        while let Some(e) = s.next_element::<Element>()? {
            (self.each)(*self.count, e);
            *self.count += 1;
        }
        Ok(())
    }
}
