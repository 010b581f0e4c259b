//! A recipe: the names and types of the fields of one data package, with their encoding.

use super::protocol::{FieldType, SetupReply};
use super::types::{ByteReader, DataType, Value};
use crate::error::{Error, ProtocolError};

/// The fields of an accepted input or output recipe, in package order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recipe {
    /// The id the controller gave it.
    pub id: u8,
    /// Field names and types.
    pub fields: Vec<(String, DataType)>,
}

impl Recipe {
    /// The recipe for `names` as the controller answered in `reply`.
    ///
    /// Errors: a `NOT_FOUND` name ([`Error::VariablesNotFound`], all of them listed), an
    /// `IN_USE` input ([`Error::VariablesInUse`]), or a reply with another number of types
    /// than names asked for.
    pub fn from_reply(names: &[String], reply: &SetupReply, peer: &str) -> Result<Self, Error> {
        let not_found = collect(names, reply, FieldType::NotFound);
        if !not_found.is_empty() {
            return Err(Error::VariablesNotFound { names: not_found });
        }
        let in_use = collect(names, reply, FieldType::InUse);
        if !in_use.is_empty() {
            return Err(Error::VariablesInUse { names: in_use });
        }
        if reply.types.len() != names.len() {
            return Err(Error::Protocol {
                peer: peer.to_owned(),
                source: ProtocolError::ValueCount {
                    recipe_id: reply.recipe_id,
                    expected: names.len(),
                    actual: reply.types.len(),
                },
            });
        }
        let fields = names
            .iter()
            .zip(&reply.types)
            .filter_map(|(name, t)| match t {
                FieldType::Type(t) => Some((name.clone(), *t)),
                FieldType::NotFound | FieldType::InUse => None,
            })
            .collect();
        Ok(Self {
            id: reply.recipe_id,
            fields,
        })
    }

    /// Bytes the values take in a data package (the recipe id byte not included).
    pub fn values_len(&self) -> usize {
        self.fields.iter().map(|(_, t)| t.size()).sum()
    }

    /// The position of field `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|(n, _)| n == name)
    }

    /// Encodes `values` (one per field, same types) as the payload of a `U` package.
    pub fn encode(&self, values: &[Value]) -> Result<Vec<u8>, ProtocolError> {
        if values.len() != self.fields.len() {
            return Err(ProtocolError::ValueCount {
                recipe_id: self.id,
                expected: self.fields.len(),
                actual: values.len(),
            });
        }
        let mut out = Vec::with_capacity(self.values_len());
        for (index, ((name, t), value)) in self.fields.iter().zip(values).enumerate() {
            if value.data_type() != *t {
                return Err(ProtocolError::ValueType {
                    index,
                    name: name.clone(),
                    expected: *t,
                    actual: value.data_type(),
                });
            }
            value.encode(&mut out);
        }
        Ok(out)
    }

    /// Decodes the values of a `U` package (its payload after the recipe id).
    pub fn decode(&self, values: &[u8]) -> Result<Vec<Value>, ProtocolError> {
        if values.len() != self.values_len() {
            return Err(ProtocolError::RecipeLength {
                recipe_id: self.id,
                expected: self.values_len(),
                actual: values.len(),
            });
        }
        let mut r = ByteReader::new(values);
        self.fields
            .iter()
            .map(|(_, t)| Value::decode(*t, &mut r))
            .collect()
    }
}

fn collect(names: &[String], reply: &SetupReply, which: FieldType) -> Vec<String> {
    names
        .iter()
        .zip(&reply.types)
        .filter(|(_, t)| **t == which)
        .map(|(n, _)| n.clone())
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn a_recipe_encodes_and_decodes_its_values() {
        let reply = SetupReply {
            recipe_id: 3,
            types: vec![
                FieldType::Type(DataType::Double),
                FieldType::Type(DataType::Vector6d),
                FieldType::Type(DataType::Int32),
            ],
        };
        let recipe = Recipe::from_reply(
            &names(&["timestamp", "actual_q", "robot_mode"]),
            &reply,
            "peer",
        )
        .unwrap();
        assert_eq!(recipe.values_len(), 8 + 48 + 4);
        assert_eq!(recipe.index_of("robot_mode"), Some(2));
        let values = [
            Value::Double(12.5),
            Value::Vector6d([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
            Value::Int32(7),
        ];
        let bytes = recipe.encode(&values).unwrap();
        assert_eq!(&bytes[..8], &12.5f64.to_be_bytes());
        assert_eq!(&bytes[56..], &[0, 0, 0, 7]);
        assert_eq!(recipe.decode(&bytes).unwrap(), values);
        assert!(matches!(
            recipe.decode(&bytes[1..]).unwrap_err(),
            ProtocolError::RecipeLength {
                expected: 60,
                actual: 59,
                ..
            }
        ));
        assert!(matches!(
            recipe.encode(&values[..2]).unwrap_err(),
            ProtocolError::ValueCount { .. }
        ));
        let wrong = [values[0], values[1], Value::Uint32(7)];
        assert!(matches!(
            recipe.encode(&wrong).unwrap_err(),
            ProtocolError::ValueType { index: 2, .. }
        ));
    }

    #[test]
    fn not_found_and_in_use_names_are_listed() {
        let reply = SetupReply {
            recipe_id: 0,
            types: vec![
                FieldType::Type(DataType::Double),
                FieldType::NotFound,
                FieldType::NotFound,
            ],
        };
        let err = Recipe::from_reply(
            &names(&["timestamp", "bogus", "payload_inertia"]),
            &reply,
            "p",
        )
        .unwrap_err();
        assert_eq!(
            err,
            Error::VariablesNotFound {
                names: names(&["bogus", "payload_inertia"])
            }
        );
        assert!(err.to_string().contains("bogus, payload_inertia"), "{err}");
        let reply = SetupReply {
            recipe_id: 0,
            types: vec![FieldType::InUse],
        };
        assert!(matches!(
            Recipe::from_reply(&names(&["input_int_register_0"]), &reply, "p").unwrap_err(),
            Error::VariablesInUse { .. }
        ));
        let reply = SetupReply {
            recipe_id: 1,
            types: vec![FieldType::Type(DataType::Double)],
        };
        assert!(matches!(
            Recipe::from_reply(&names(&["a", "b"]), &reply, "p").unwrap_err(),
            Error::Protocol { .. }
        ));
    }
}
