//! JSON Schemas (draft 2020-12) of the daemon log's channels, written into the MCAP file as
//! `jsonschema` schemas of `json` channels, the pair Foxglove decodes: they name every field
//! and its type, so a viewer can offer and plot the fields before reading a message. Numbers
//! admit `null`, which is how JSON carries a NaN (a hand pose without task-space arms, a
//! sensor fault).

use serde_json::{json, Value};

fn number() -> Value {
    json!({ "type": ["number", "null"] })
}

fn count() -> Value {
    json!({ "type": "integer", "minimum": 0 })
}

fn boolean() -> Value {
    json!({ "type": "boolean" })
}

fn string() -> Value {
    json!({ "type": "string" })
}

fn nullable_string() -> Value {
    json!({ "type": ["string", "null"] })
}

/// `n` numbers.
fn vector(n: usize) -> Value {
    json!({ "type": "array", "items": number(), "minItems": n, "maxItems": n })
}

/// The arm joints in use (0, 2 or 14 of them).
fn joints() -> Value {
    json!({ "type": "array", "items": number(), "maxItems": 14 })
}

/// An object with exactly these fields.
fn object(title: &str, fields: &[(&str, Value)]) -> Value {
    let properties: serde_json::Map<String, Value> = fields.iter().map(|(k, v)| ((*k).to_owned(), v.clone())).collect();
    let required: Vec<&str> = fields.iter().map(|(k, _)| *k).collect();
    json!({ "title": title, "type": "object", "properties": properties, "required": required, "additionalProperties": false })
}

fn nullable(schema: Value) -> Value {
    json!({ "anyOf": [schema, { "type": "null" }] })
}

/// The schema of a log channel (the schema names of `log::CHANNELS`); `None` for an unknown one.
pub fn channel_schema(schema_name: &str) -> Option<Value> {
    let tick = ("tick", count());
    let mut schema = match schema_name {
        "ballbot.Config" => object(schema_name, &[("toml", string())]),
        "ballbot.Sensors" => object(
            schema_name,
            &[
                tick,
                ("received", boolean()),
                ("fresh", boolean()),
                ("t", number()),
                ("seq", count()),
                ("lean", vector(2)),
                ("yaw", number()),
                ("rate", vector(3)),
                ("ball_angle", vector(2)),
                ("n_arm", count()),
                ("legs_deployed", count()),
                ("arm_position", joints()),
                ("arm_position_incremental", joints()),
                ("arm_torque", joints()),
            ],
        ),
        "ballbot.Command" => object(
            schema_name,
            &[tick, ("seq", count()), ("drive", vector(2)), ("yaw", number()), ("arm", joints()), ("legs", count())],
        ),
        "ballbot.Estimates" => object(
            schema_name,
            &[
                tick,
                ("ball", vector(2)),
                ("ball_ref", vector(2)),
                ("ball_error", number()),
                ("lean_command", vector(2)),
                ("com_lean", vector(2)),
                ("payload_kg", number()),
                ("hands", json!({ "type": "array", "items": vector(7), "minItems": 2, "maxItems": 2 })),
                ("task_mode", json!({ "type": "array", "items": boolean(), "minItems": 2, "maxItems": 2 })),
            ],
        ),
        "ballbot.Supervisor" => {
            let stats = [
                ("received", count()),
                ("lost", count()),
                ("corrupt", count()),
                ("replayed", count()),
                ("out_of_window", count()),
                ("unauthenticated", count()),
                ("foreign", count()),
                ("resynchronised", count()),
                ("refused_commands", count()),
            ];
            let mut board = vec![("name", string())];
            board.extend(stats.iter().cloned());
            board.push(("command_age", count()));
            let mut link = stats.to_vec();
            link.push(("overflow", count()));
            object(
                schema_name,
                &[
                    tick,
                    ("mode", string()),
                    ("legs_phase", boolean()),
                    ("loss_run", count()),
                    ("link", object("ballbot.LinkStats", &link)),
                    (
                        "drivers",
                        json!({ "type": "array", "items": object("ballbot.DriverLink", &board), "maxItems": 16 }),
                    ),
                    ("base_driver", count()),
                ],
            )
        }
        "ballbot.Timing" => object(
            schema_name,
            &[
                tick,
                ("wall_ns", count()),
                ("late_ns", count()),
                ("compute_ns", count()),
                ("overrun", boolean()),
                ("arms_ran", boolean()),
            ],
        ),
        "ballbot.Inputs" => object(
            schema_name,
            &[
                tick,
                ("overrun", boolean()),
                ("stalled", boolean()),
                ("request", nullable_string()),
                ("target", nullable(object("ballbot.Target", &[("ball", vector(2)), ("yaw", number())]))),
                (
                    "ee",
                    nullable(object(
                        "ballbot.EeTarget",
                        &[
                            ("hand", string()),
                            ("position", vector(3)),
                            ("orientation", vector(4)),
                            ("duration", number()),
                        ],
                    )),
                ),
                ("refused", nullable_string()),
            ],
        ),
        "ballbot.Events" => {
            let fault = object("ballbot.Fault", &[("fault", string()), ("count", count())]);
            let driver =
                object("ballbot.DriverFault", &[("fault", string()), ("driver", string()), ("count", count())]);
            let mode = object("ballbot.ModeChange", &[("from", string()), ("to", string()), ("cause", string())]);
            let joint_limit = object("ballbot.JointLimit", &[("joint_limit", string())]);
            object(
                schema_name,
                &[
                    tick,
                    (
                        "events",
                        json!({ "type": "array", "items": { "oneOf": [fault, driver, mode, joint_limit] }, "minItems": 1 }),
                    ),
                ],
            )
        }
        "ballbot.MpcHandOff" => object(
            schema_name,
            &[
                tick,
                ("requested", json!({ "type": ["boolean", "null"] })),
                ("received", json!({ "type": "array", "items": count(), "maxItems": 4 })),
            ],
        ),
        _ => return None,
    };
    if let Some(map) = schema.as_object_mut() {
        map.insert("$schema".into(), json!("https://json-schema.org/draft/2020-12/schema"));
    }
    Some(schema)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_log_channel_has_a_schema_of_objects_with_required_fields() {
        for (topic, name) in super::super::log::CHANNELS {
            let schema = channel_schema(name).unwrap_or_else(|| panic!("{topic}: no schema {name}"));
            assert_eq!(schema["type"], "object", "{topic}");
            let required = schema["required"].as_array().map_or(0, Vec::len);
            let properties = schema["properties"].as_object().map_or(0, |p| p.len());
            assert!(required > 0 && required == properties, "{topic}: {required} required of {properties}");
        }
        assert!(channel_schema("ballbot.Nothing").is_none());
    }
}
