//! The shape of `summary.json`, traced from the [`Summary`] type itself, so
//! the keys an `[expect]` bound may name never drift from what the rig
//! writes: a metric added to `Metrics` (or a figure to `TimingSummary`) is
//! a valid expectation key the moment it exists.
//!
//! The trace is a small serde `Deserializer` that answers every request with
//! a neutral value and records what was asked for: `deserialize_struct`
//! names every field, numbers ask for numbers, `Option<T>` is looked
//! through, `serde_json::Value` (`deserialize_any`) is open.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::fmt;
use std::rc::Rc;

use serde::de::{self, DeserializeSeed, Deserializer, IntoDeserializer, Visitor};
use serde::Deserialize;

use crate::summary::Summary;

/// What one key of `summary.json` holds.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// An integer or a float (maybe null).
    Number,
    Text,
    Bool,
    /// A JSON object with these keys.
    Object(BTreeMap<String, Shape>),
    /// A JSON array of these.
    List(Box<Shape>),
    /// Free-form (a `serde_json::Value` or a map): any key below it.
    Open,
    /// The trace could not look inside (a type with a custom `Deserialize`).
    Opaque,
}

impl Shape {
    /// The shape at a dotted path, `None` if the path does not exist.
    pub fn at(&self, path: &str) -> Option<&Shape> {
        let mut here = self;
        for part in path.split('.') {
            here = match here {
                Shape::Object(fields) => fields.get(part)?,
                Shape::Open => return Some(&Shape::Open),
                _ => return None,
            };
        }
        Some(here)
    }

    /// Every dotted path to a number below this shape, sorted.
    pub fn number_paths(&self, prefix: &str) -> Vec<String> {
        let mut out = Vec::new();
        if let Shape::Object(fields) = self {
            for (k, v) in fields {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match v {
                    Shape::Number => out.push(p),
                    Shape::Object(_) => out.extend(v.number_paths(&p)),
                    _ => {}
                }
            }
        }
        out
    }
}

/// The shape of `summary.json` (computed once).
pub fn summary_shape() -> &'static Shape {
    static SHAPE: std::sync::OnceLock<Shape> = std::sync::OnceLock::new();
    SHAPE.get_or_init(trace::<Summary>)
}

/// Trace a type. Each top-level field is traced on its own (the others are
/// left out of the map and reported missing), so a field whose type cannot
/// be traced all the way (`parameters`) does not hide the fields after it.
pub fn trace<T: for<'de> Deserialize<'de>>() -> Shape {
    let root = Node::new();
    // The first pass learns the field names (and traces them in order).
    let _ = T::deserialize(Tracer {
        node: root.clone(),
        only: None,
    });
    let names: Vec<&'static str> = match &*root.0.borrow() {
        Kind::Object(fields) => fields.iter().map(|(n, _)| *n).collect(),
        _ => vec![],
    };
    for name in names {
        let _ = T::deserialize(Tracer {
            node: root.clone(),
            only: Some(name),
        });
    }
    root.finish()
}

#[derive(Debug)]
enum Kind {
    Unknown,
    Number,
    Text,
    Bool,
    Open,
    List(Node),
    Object(Vec<(&'static str, Node)>),
}

#[derive(Debug, Clone)]
struct Node(Rc<RefCell<Kind>>);

impl Node {
    fn new() -> Node {
        Node(Rc::new(RefCell::new(Kind::Unknown)))
    }

    fn set(&self, k: Kind) {
        *self.0.borrow_mut() = k;
    }

    fn finish(&self) -> Shape {
        match &*self.0.borrow() {
            Kind::Unknown => Shape::Opaque,
            Kind::Number => Shape::Number,
            Kind::Text => Shape::Text,
            Kind::Bool => Shape::Bool,
            Kind::Open => Shape::Open,
            Kind::List(n) => Shape::List(Box::new(n.finish())),
            Kind::Object(fields) => Shape::Object(
                fields
                    .iter()
                    .map(|(k, n)| (k.to_string(), n.finish()))
                    .collect(),
            ),
        }
    }

    /// The child node of a struct field, created on first use and kept
    /// across passes.
    fn field(&self, fields: &'static [&'static str], name: &'static str) -> Node {
        let mut k = self.0.borrow_mut();
        if !matches!(&*k, Kind::Object(_)) {
            *k = Kind::Object(fields.iter().map(|f| (*f, Node::new())).collect());
        }
        match &*k {
            Kind::Object(v) => v
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, n)| n.clone())
                .unwrap_or_else(Node::new),
            _ => unreachable!(),
        }
    }
}

#[derive(Debug)]
struct TraceError(String);

impl fmt::Display for TraceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for TraceError {}

impl de::Error for TraceError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        TraceError(msg.to_string())
    }
}

struct Tracer {
    node: Node,
    /// Offer only this field of the next struct (top level only).
    only: Option<&'static str>,
}

impl Tracer {
    fn child(node: Node) -> Tracer {
        Tracer { node, only: None }
    }
}

macro_rules! number {
    ($($method:ident => $visit:ident($v:expr)),* $(,)?) => {
        $(fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
            self.node.set(Kind::Number);
            visitor.$visit($v)
        })*
    };
}

impl<'de> Deserializer<'de> for Tracer {
    type Error = TraceError;

    number! {
        deserialize_i8 => visit_i8(0), deserialize_i16 => visit_i16(0), deserialize_i32 => visit_i32(0),
        deserialize_i64 => visit_i64(0), deserialize_i128 => visit_i128(0), deserialize_u8 => visit_u8(0),
        deserialize_u16 => visit_u16(0), deserialize_u32 => visit_u32(0), deserialize_u64 => visit_u64(0),
        deserialize_u128 => visit_u128(0), deserialize_f32 => visit_f32(0.0), deserialize_f64 => visit_f64(0.0),
    }

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.node.set(Kind::Open);
        visitor.visit_unit()
    }

    fn deserialize_bool<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.node.set(Kind::Bool);
        visitor.visit_bool(false)
    }

    fn deserialize_char<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.node.set(Kind::Text);
        visitor.visit_char('a')
    }

    fn deserialize_str<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.node.set(Kind::Text);
        visitor.visit_str("")
    }

    fn deserialize_string<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.deserialize_str(visitor)
    }

    fn deserialize_bytes<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.node.set(Kind::Text);
        visitor.visit_bytes(&[])
    }

    fn deserialize_byte_buf<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.deserialize_bytes(visitor)
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        visitor.visit_some(self)
    }

    fn deserialize_unit<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.node.set(Kind::Text);
        visitor.visit_unit()
    }

    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, TraceError> {
        self.deserialize_unit(visitor)
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, TraceError> {
        visitor.visit_newtype_struct(self)
    }

    fn deserialize_seq<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        let elem = Node::new();
        self.node.set(Kind::List(elem.clone()));
        visitor.visit_seq(Elements {
            node: elem,
            left: 1,
        })
    }

    fn deserialize_tuple<V: Visitor<'de>>(
        self,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, TraceError> {
        let elem = Node::new();
        self.node.set(Kind::List(elem.clone()));
        visitor.visit_seq(Elements {
            node: elem,
            left: len,
        })
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, TraceError> {
        self.deserialize_tuple(len, visitor)
    }

    fn deserialize_map<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.node.set(Kind::Open);
        visitor.visit_map(Fields {
            node: self.node,
            all: &[],
            offered: Vec::new(),
            current: None,
        })
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, TraceError> {
        self.node
            .field(fields, fields.first().copied().unwrap_or(""));
        let offered: Vec<&'static str> = match self.only {
            Some(one) => vec![one],
            None => fields.to_vec(),
        };
        visitor.visit_map(Fields {
            node: self.node,
            all: fields,
            offered,
            current: None,
        })
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, TraceError> {
        self.node.set(Kind::Text);
        visitor.visit_enum(Variant {
            node: self.node,
            name: variants.first().copied().unwrap_or(""),
        })
    }

    fn deserialize_identifier<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        self.deserialize_str(visitor)
    }

    fn deserialize_ignored_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, TraceError> {
        visitor.visit_unit()
    }
}

struct Elements {
    node: Node,
    left: usize,
}

impl<'de> de::SeqAccess<'de> for Elements {
    type Error = TraceError;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, TraceError> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        seed.deserialize(Tracer::child(self.node.clone())).map(Some)
    }
}

struct Fields {
    node: Node,
    all: &'static [&'static str],
    /// Keys still to offer, in order.
    offered: Vec<&'static str>,
    current: Option<&'static str>,
}

impl<'de> de::MapAccess<'de> for Fields {
    type Error = TraceError;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, TraceError> {
        if self.offered.is_empty() {
            return Ok(None);
        }
        let key = self.offered.remove(0);
        self.current = Some(key);
        seed.deserialize(key.into_deserializer()).map(Some)
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(
        &mut self,
        seed: V,
    ) -> Result<V::Value, TraceError> {
        let key = self
            .current
            .take()
            .ok_or_else(|| TraceError("value before key".into()))?;
        let node = self.node.field(self.all, key);
        seed.deserialize(Tracer::child(node))
    }
}

struct Variant {
    node: Node,
    name: &'static str,
}

impl<'de> de::EnumAccess<'de> for Variant {
    type Error = TraceError;
    type Variant = Tracer;

    fn variant_seed<V: DeserializeSeed<'de>>(
        self,
        seed: V,
    ) -> Result<(V::Value, Tracer), TraceError> {
        let v = seed.deserialize(self.name.into_deserializer())?;
        Ok((v, Tracer::child(self.node)))
    }
}

impl<'de> de::VariantAccess<'de> for Tracer {
    type Error = TraceError;

    fn unit_variant(self) -> Result<(), TraceError> {
        Ok(())
    }

    fn newtype_variant_seed<T: DeserializeSeed<'de>>(
        self,
        seed: T,
    ) -> Result<T::Value, TraceError> {
        seed.deserialize(self)
    }

    fn tuple_variant<V: Visitor<'de>>(
        self,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, TraceError> {
        self.deserialize_tuple(len, visitor)
    }

    fn struct_variant<V: Visitor<'de>>(
        self,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, TraceError> {
        self.deserialize_struct("", fields, visitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(v: &serde_json::Value) -> Vec<String> {
        v.as_object()
            .map(|o| o.keys().cloned().collect())
            .unwrap_or_default()
    }

    #[test]
    fn every_metric_and_timing_figure_is_a_number() {
        let shape = summary_shape();
        // Cross-check with what serialisation writes.
        for k in keys(&serde_json::to_value(crate::metrics::Metrics::default()).unwrap()) {
            assert_eq!(
                shape.at(&format!("metrics.{k}")),
                Some(&Shape::Number),
                "metrics.{k}"
            );
        }
        let t = hil_bus::timing::TimingSummary {
            e2e_latency_us: Some(Default::default()),
            ..Default::default()
        };
        let tv = serde_json::to_value(t).unwrap();
        for process in hil_core::tasks::names() {
            for k in keys(&tv) {
                let p = format!("timing.{process}.{k}");
                let s = shape.at(&p).unwrap_or_else(|| panic!("{p} missing"));
                if tv[&k].is_object() {
                    for q in keys(&tv[&k]) {
                        assert_eq!(s.at(&q), Some(&Shape::Number), "{p}.{q}");
                    }
                } else {
                    assert_eq!(s, &Shape::Number, "{p}");
                }
            }
        }
        for p in [
            "timing.e2e_latency_us.p99",
            "duration_s",
            "wall_s",
            "loop_wall_s",
            "trace.samples",
            "trace.dropped",
        ] {
            assert_eq!(shape.at(p), Some(&Shape::Number), "{p}");
        }
        assert_eq!(shape.at("outcome"), Some(&Shape::Text));
        // summary.rt is typed: its per-process maps are open, its own keys not.
        assert_eq!(
            shape.at("rt.obtained.plant.sched_policy"),
            Some(&Shape::Open)
        );
        assert_eq!(shape.at("rt.instance"), Some(&Shape::Text));
        assert!(shape.at("rt.no_such_key").is_none());
        assert!(shape.at("metrics.no_such_metric").is_none());
        assert!(shape.at("timing.plant.deadline_misses.p99").is_none());
        assert!(matches!(shape.at("faults"), Some(Shape::List(_))));
        match shape.at("warnings") {
            Some(Shape::List(w)) => assert_eq!(
                (w.at("kind"), w.at("detail")),
                (Some(&Shape::Text), Some(&Shape::Text))
            ),
            other => panic!("warnings: {other:?}"),
        }
        // The trace goes on past `parameters` (a field of custom types).
        assert!(matches!(shape.at("parameters"), Some(Shape::Object(_))));
    }

    #[test]
    fn a_top_level_field_that_cannot_be_traced_does_not_hide_the_others() {
        #[derive(Deserialize)]
        #[allow(dead_code)]
        struct Picky(u32);
        #[derive(Deserialize)]
        #[allow(dead_code)]
        struct Doc {
            a: f64,
            #[serde(deserialize_with = "refuse")]
            b: Picky,
            c: Inner,
        }
        #[derive(Deserialize)]
        #[allow(dead_code)]
        struct Inner {
            x: Option<u64>,
            y: Vec<[f64; 2]>,
        }
        fn refuse<'de, D: Deserializer<'de>>(_: D) -> Result<Picky, D::Error> {
            Err(de::Error::custom("no"))
        }
        let s = trace::<Doc>();
        assert_eq!(s.at("a"), Some(&Shape::Number));
        assert_eq!(s.at("b"), Some(&Shape::Opaque));
        assert_eq!(s.at("c.x"), Some(&Shape::Number));
        assert_eq!(
            s.at("c.y"),
            Some(&Shape::List(Box::new(Shape::List(Box::new(Shape::Number)))))
        );
        assert_eq!(s.number_paths(""), vec!["a".to_string(), "c.x".to_string()]);
    }
}
