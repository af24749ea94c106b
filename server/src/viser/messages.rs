//! The viser 1.1.1 messages scanforge sends, with their fields as `viser/_messages.py` declares
//! them (`shared/design/viser-protocol.md` §4). Scene nodes carry `owner: ""` (broadcast) and
//! `virtual: false`.

use super::wire::{Msg, f32_bytes, map, message, placeholder};
use rmpv::Value;

fn rgb(c: [u8; 3]) -> Value {
    Value::Array(c.iter().map(|&v| Value::from(v)).collect())
}

fn vec3(v: [f64; 3]) -> Value {
    Value::Array(v.iter().map(|&x| Value::F64(x)).collect())
}

fn node(kind: &str, name: &str, props: Value, buffers: Vec<Vec<u8>>) -> Msg {
    message(
        kind,
        vec![
            ("name", Value::from(name)),
            ("owner", Value::from("")),
            ("virtual", Value::Boolean(false)),
            ("props", props),
        ],
        buffers,
    )
}

/// A coordinate frame; with `show_axes` it draws them.
pub fn frame(name: &str, show_axes: bool, axes_length: f64) -> Msg {
    let props = map(vec![
        ("show_axes", Value::Boolean(show_axes)),
        ("axes_length", Value::F64(axes_length)),
        ("axes_radius", Value::F64(axes_length / 40.0)),
        ("origin_radius", Value::F64(axes_length / 20.0)),
        ("origin_color", rgb([236, 236, 0])),
        ("scale", Value::F64(1.0)),
    ]);
    node("FrameMessage", name, props, vec![])
}

/// Points (f32, flat xyz) with one colour per point.
pub fn point_cloud(name: &str, points: &[[f32; 3]], colors: &[[u8; 3]], point_size: f64) -> Msg {
    let props = map(vec![
        ("points", placeholder(0, "<f4")),
        ("colors", placeholder(1, "|u1")),
        ("point_size", Value::F64(point_size)),
        ("point_shape", Value::from("square")),
        ("precision", Value::from("float32")),
        ("scale", Value::F64(1.0)),
        ("point_shading", Value::from("flat")),
    ]);
    node("PointCloudMessage", name, props, vec![f32_bytes(points), colors.iter().flatten().copied().collect()])
}

/// A whole GLB (the route for vertex-coloured meshes in 1.1.1).
pub fn glb(name: &str, glb_data: Vec<u8>) -> Msg {
    let props = map(vec![
        ("glb_data", Value::Binary(glb_data)),
        ("cast_shadow", Value::Boolean(false)),
        ("receive_shadow", Value::Boolean(false)),
        ("scale", Value::F64(1.0)),
    ]);
    node("GlbMessage", name, props, vec![])
}

pub fn set_orientation(name: &str, wxyz: [f64; 4]) -> Msg {
    message(
        "SetOrientationMessage",
        vec![
            ("name", Value::from(name)),
            ("wxyz", Value::Array(wxyz.iter().map(|&v| Value::F64(v)).collect())),
            ("owner", Value::from("")),
        ],
        vec![],
    )
}

pub fn visibility(name: &str, visible: bool) -> Msg {
    message(
        "SetSceneNodeVisibilityMessage",
        vec![("name", Value::from(name)), ("visible", Value::Boolean(visible)), ("owner", Value::from(""))],
        vec![],
    )
}

pub fn remove(name: &str) -> Msg {
    message("RemoveSceneNodeMessage", vec![("name", Value::from(name)), ("owner", Value::from(""))], vec![])
}

pub fn camera_position(position: [f64; 3]) -> Msg {
    message("SetCameraPositionMessage", vec![("position", vec3(position)), ("initial", Value::Boolean(true))], vec![])
}

pub fn camera_look_at(look_at: [f64; 3]) -> Msg {
    message("SetCameraLookAtMessage", vec![("look_at", vec3(look_at)), ("initial", Value::Boolean(true))], vec![])
}

pub fn gui_markdown(uuid: &str, order: f64, markdown: &str) -> Msg {
    let props = map(vec![
        ("order", Value::F64(order)),
        ("_markdown", Value::from(markdown)),
        ("visible", Value::Boolean(true)),
    ]);
    message(
        "GuiMarkdownMessage",
        vec![("uuid", Value::from(uuid)), ("container_uuid", Value::from("root")), ("props", props)],
        vec![],
    )
}

pub fn gui_update(uuid: &str, markdown: &str) -> Msg {
    message(
        "GuiUpdateMessage",
        vec![("uuid", Value::from(uuid)), ("updates", map(vec![("_markdown", Value::from(markdown))]))],
        vec![],
    )
}

pub fn theme() -> Msg {
    message(
        "ThemeConfigurationMessage",
        vec![
            ("titlebar_content", Value::Nil),
            ("control_layout", Value::from("floating")),
            ("control_width", Value::from("medium")),
            ("show_logo", Value::Boolean(false)),
            ("show_share_button", Value::Boolean(false)),
            ("dark_mode", Value::Boolean(false)),
            ("colors", Value::Nil),
        ],
        vec![],
    )
}

pub fn replay_done() -> Msg {
    message("ReplayDoneMessage", vec![], vec![])
}

/// World up = +z (`SetOrientationMessage` on the root, value from viser's `set_up_direction`).
pub const Z_UP_WXYZ: [f64; 4] = [0.5, -0.5, 0.5, 0.5];
