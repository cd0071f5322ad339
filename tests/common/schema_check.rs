//! A recorded message against its channel's schema as the file holds it,
//! the way Foxglove takes it: JSON by its JSON Schema, protobuf by its
//! type in the channel's descriptor set (every field of the type on the
//! wire with its wire type and nothing else, nested types likewise).

use prost::Message as _;
use prost::encoding::{self, DecodeContext, WireType};
use prost_types::field_descriptor_proto::Type;
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorSet};

/// One channel's schema, ready to check its messages.
pub enum SchemaCheck {
    Json(jsonschema::Validator),
    Protobuf {
        set: FileDescriptorSet,
        name: String,
    },
}

impl SchemaCheck {
    pub fn of(encoding: &str, name: &str, data: &[u8]) -> Self {
        match encoding {
            "jsonschema" => {
                let schema: serde_json::Value = serde_json::from_slice(data).unwrap();
                Self::Json(jsonschema::validator_for(&schema).expect("valid schema"))
            }
            "protobuf" => {
                let set = FileDescriptorSet::decode(data).unwrap();
                let check = Self::Protobuf {
                    set,
                    name: name.to_string(),
                };
                check.message(name);
                check
            }
            other => panic!("{name}: schema encoding {other}"),
        }
    }

    pub fn validate(&self, data: &[u8]) -> Result<(), String> {
        match self {
            Self::Json(validator) => {
                let value: serde_json::Value =
                    serde_json::from_slice(data).map_err(|e| e.to_string())?;
                validator
                    .validate(&value)
                    .map_err(|e| format!("{value}: {e}"))
            }
            Self::Protobuf { name, .. } => self.validate_as(name, data),
        }
    }

    /// The type's field paths, nested ones as `state.x1`, in field order.
    pub fn field_paths(&self) -> Vec<String> {
        match self {
            Self::Json(_) => panic!("field paths of a protobuf type only"),
            Self::Protobuf { name, .. } => self.paths_of(name, ""),
        }
    }

    fn paths_of(&self, name: &str, prefix: &str) -> Vec<String> {
        (self.message(name).field.iter())
            .flat_map(|field| match nested(field) {
                Some(inner) => self.paths_of(inner, &format!("{prefix}{}.", field.name())),
                None => vec![format!("{prefix}{}", field.name())],
            })
            .collect()
    }

    fn message(&self, name: &str) -> &DescriptorProto {
        let Self::Protobuf { set, .. } = self else {
            unreachable!("messages are protobuf's")
        };
        let (package, short) = name.rsplit_once('.').unwrap();
        (set.file.iter())
            .filter(|f| f.package() == package)
            .flat_map(|f| &f.message_type)
            .find(|m| m.name() == short)
            .unwrap_or_else(|| panic!("{name} is not in its descriptor set"))
    }

    fn validate_as(&self, name: &str, data: &[u8]) -> Result<(), String> {
        let fields = &self.message(name).field;
        let mut buf = data;
        let mut found = Vec::new();
        while !buf.is_empty() {
            let (tag, wire) = encoding::decode_key(&mut buf).map_err(|e| e.to_string())?;
            let Some(field) = fields.iter().find(|f| f.number() as u32 == tag) else {
                return Err(format!("{name}: field {tag} is not in the type"));
            };
            if wire_of(field) != wire {
                return Err(format!("{name}.{}: wire type {wire:?}", field.name()));
            }
            if let Some(inner) = nested(field) {
                let length = encoding::decode_varint(&mut buf).map_err(|e| e.to_string())?;
                let (body, rest) = buf.split_at(length as usize);
                self.validate_as(inner, body)?;
                buf = rest;
            } else {
                encoding::skip_field(wire, tag, &mut buf, DecodeContext::default())
                    .map_err(|e| e.to_string())?;
            }
            found.push(tag);
        }
        match fields
            .iter()
            .find(|f| !found.contains(&(f.number() as u32)))
        {
            Some(missing) => Err(format!("{name}.{} is not on the wire", missing.name())),
            None => Ok(()),
        }
    }
}

/// A message-typed field's type (`tandem.State`).
fn nested(field: &FieldDescriptorProto) -> Option<&str> {
    (field.r#type() == Type::Message).then(|| field.type_name().trim_start_matches('.'))
}

fn wire_of(field: &FieldDescriptorProto) -> WireType {
    match field.r#type() {
        Type::Double | Type::Fixed64 | Type::Sfixed64 => WireType::SixtyFourBit,
        Type::Float | Type::Fixed32 | Type::Sfixed32 => WireType::ThirtyTwoBit,
        Type::Message | Type::String | Type::Bytes | Type::Group => WireType::LengthDelimited,
        _ => WireType::Varint,
    }
}
