//! The controller's RTDE variables: name, type, and from which software version a controller
//! has them (UR's RTDE guide; the register ranges and payload fields as SDU's ur_rtde checks
//! them). The client uses the table to check replies, the emulator to answer set-ups.
//!
//! Registers are parsed from their names: `output_int_register_N`, `output_double_register_N`
//! and `input_…` for N in 0..=47 (the upper half, 24..=47, from 3.9 / 5.3), and the bit
//! registers `…_bit_register_N` for N in 64..=127.

use super::protocol::ControllerVersion;
use super::types::DataType;
use DataType as T;
use Since::{Always, Minor, Never};

/// From which version of a controller series a variable exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Since {
    /// Every version of the series.
    Always,
    /// From this minor version of the series on (3.`minor` or 5.`minor`).
    Minor(u32),
    /// Not on this series.
    Never,
}

impl Since {
    fn admits(self, minor: u32) -> bool {
        match self {
            Always => true,
            Minor(m) => minor >= m,
            Never => false,
        }
    }
}

/// One variable of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Variable {
    /// Its type.
    pub data_type: DataType,
    /// Availability on CB3 (3.x) controllers.
    pub cb3: Since,
    /// Availability on e-Series (5.x) controllers.
    pub e_series: Since,
}

impl Variable {
    const fn always(data_type: DataType) -> Self {
        Self {
            data_type,
            cb3: Always,
            e_series: Always,
        }
    }

    const fn since(data_type: DataType, cb3: Since, e_series: Since) -> Self {
        Self {
            data_type,
            cb3,
            e_series,
        }
    }

    /// Whether a controller of `version` has it.
    pub fn available_on(&self, version: &ControllerVersion) -> bool {
        match version.major {
            0..=2 => false,
            3 | 4 => self.cb3.admits(version.minor),
            _ => self.e_series.admits(version.minor),
        }
    }
}

/// Output variables other than registers.
const OUTPUTS: &[(&str, Variable)] = &[
    ("timestamp", Variable::always(T::Double)),
    ("target_q", Variable::always(T::Vector6d)),
    ("target_qd", Variable::always(T::Vector6d)),
    ("target_qdd", Variable::always(T::Vector6d)),
    ("target_current", Variable::always(T::Vector6d)),
    ("target_moment", Variable::always(T::Vector6d)),
    ("actual_q", Variable::always(T::Vector6d)),
    ("actual_qd", Variable::always(T::Vector6d)),
    ("actual_current", Variable::always(T::Vector6d)),
    ("joint_control_output", Variable::always(T::Vector6d)),
    ("actual_TCP_pose", Variable::always(T::Vector6d)),
    ("actual_TCP_speed", Variable::always(T::Vector6d)),
    ("actual_TCP_force", Variable::always(T::Vector6d)),
    ("target_TCP_pose", Variable::always(T::Vector6d)),
    ("target_TCP_speed", Variable::always(T::Vector6d)),
    ("actual_digital_input_bits", Variable::always(T::Uint64)),
    ("joint_temperatures", Variable::always(T::Vector6d)),
    ("actual_execution_time", Variable::always(T::Double)),
    ("robot_mode", Variable::always(T::Int32)),
    ("joint_mode", Variable::always(T::Vector6Int32)),
    ("safety_mode", Variable::always(T::Int32)),
    (
        "safety_status",
        Variable::since(T::Int32, Minor(10), Minor(4)),
    ),
    ("actual_tool_accelerometer", Variable::always(T::Vector3d)),
    ("speed_scaling", Variable::always(T::Double)),
    ("target_speed_fraction", Variable::always(T::Double)),
    ("actual_momentum", Variable::always(T::Double)),
    ("actual_main_voltage", Variable::always(T::Double)),
    ("actual_robot_voltage", Variable::always(T::Double)),
    ("actual_robot_current", Variable::always(T::Double)),
    ("actual_joint_voltage", Variable::always(T::Vector6d)),
    ("actual_digital_output_bits", Variable::always(T::Uint64)),
    ("runtime_state", Variable::always(T::Uint32)),
    (
        "elbow_position",
        Variable::since(T::Vector3d, Minor(5), Always),
    ),
    (
        "elbow_velocity",
        Variable::since(T::Vector3d, Minor(5), Always),
    ),
    ("robot_status_bits", Variable::always(T::Uint32)),
    ("safety_status_bits", Variable::always(T::Uint32)),
    ("analog_io_types", Variable::always(T::Uint32)),
    ("standard_analog_input0", Variable::always(T::Double)),
    ("standard_analog_input1", Variable::always(T::Double)),
    ("standard_analog_output0", Variable::always(T::Double)),
    ("standard_analog_output1", Variable::always(T::Double)),
    ("io_current", Variable::always(T::Double)),
    ("euromap67_input_bits", Variable::always(T::Uint32)),
    ("euromap67_output_bits", Variable::always(T::Uint32)),
    ("euromap67_24V_voltage", Variable::always(T::Double)),
    ("euromap67_24V_current", Variable::always(T::Double)),
    ("tool_mode", Variable::always(T::Uint32)),
    ("tool_analog_input_types", Variable::always(T::Uint32)),
    ("tool_analog_input0", Variable::always(T::Double)),
    ("tool_analog_input1", Variable::always(T::Double)),
    ("tool_output_voltage", Variable::always(T::Int32)),
    ("tool_output_current", Variable::always(T::Double)),
    ("tool_temperature", Variable::always(T::Double)),
    ("tcp_force_scalar", Variable::always(T::Double)),
    ("output_bit_registers0_to_31", Variable::always(T::Uint32)),
    ("output_bit_registers32_to_63", Variable::always(T::Uint32)),
    ("input_bit_registers0_to_31", Variable::always(T::Uint32)),
    ("input_bit_registers32_to_63", Variable::always(T::Uint32)),
    (
        "tool_output_mode",
        Variable::since(T::Uint8, Never, Minor(2)),
    ),
    (
        "tool_digital_output0_mode",
        Variable::since(T::Uint8, Never, Minor(2)),
    ),
    (
        "tool_digital_output1_mode",
        Variable::since(T::Uint8, Never, Minor(2)),
    ),
    ("payload", Variable::since(T::Double, Minor(11), Minor(5))),
    (
        "payload_cog",
        Variable::since(T::Vector3d, Minor(11), Minor(5)),
    ),
    (
        "payload_inertia",
        Variable::since(T::Vector6d, Minor(15), Minor(11)),
    ),
    ("script_control_line", Variable::always(T::Uint32)),
    (
        "ft_raw_wrench",
        Variable::since(T::Vector6d, Never, Minor(9)),
    ),
    (
        "actual_current_as_torque",
        Variable::since(T::Vector6d, Never, Minor(23)),
    ),
];

/// Input variables other than registers.
const INPUTS: &[(&str, Variable)] = &[
    ("speed_slider_mask", Variable::always(T::Uint32)),
    ("speed_slider_fraction", Variable::always(T::Double)),
    ("standard_digital_output_mask", Variable::always(T::Uint8)),
    ("standard_digital_output", Variable::always(T::Uint8)),
    (
        "configurable_digital_output_mask",
        Variable::always(T::Uint8),
    ),
    ("configurable_digital_output", Variable::always(T::Uint8)),
    ("tool_digital_output_mask", Variable::always(T::Uint8)),
    ("tool_digital_output", Variable::always(T::Uint8)),
    ("standard_analog_output_mask", Variable::always(T::Uint8)),
    ("standard_analog_output_type", Variable::always(T::Uint8)),
    ("standard_analog_output_0", Variable::always(T::Double)),
    ("standard_analog_output_1", Variable::always(T::Double)),
    ("input_bit_registers0_to_31", Variable::always(T::Uint32)),
    ("input_bit_registers32_to_63", Variable::always(T::Uint32)),
    ("external_force_torque", Variable::always(T::Vector6d)),
];

/// A general-purpose register named in a recipe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Register {
    /// `…_int_register_N`, N in 0..=47.
    Int(usize),
    /// `…_double_register_N`, N in 0..=47.
    Double(usize),
    /// `…_bit_register_N`, N in 64..=127.
    Bit(usize),
}

/// Which side of the controller a register is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// `input_…`: written by RTDE clients, read by programs.
    Input,
    /// `output_…`: written by programs, read by RTDE clients.
    Output,
}

/// Integer and double registers per side.
pub const REGISTER_COUNT: usize = 48;

/// Parses `input_int_register_42` and friends.
pub fn parse_register(name: &str) -> Option<(Side, Register)> {
    let (side, rest) = if let Some(rest) = name.strip_prefix("input_") {
        (Side::Input, rest)
    } else {
        (Side::Output, name.strip_prefix("output_")?)
    };
    let (kind, number) = rest.split_once("_register_")?;
    if number.is_empty() || !number.bytes().all(|b| b.is_ascii_digit()) || number.len() > 3 {
        return None;
    }
    if number.len() > 1 && number.starts_with('0') {
        return None;
    }
    let n: usize = number.parse().ok()?;
    let register = match kind {
        "int" if n < REGISTER_COUNT => Register::Int(n),
        "double" if n < REGISTER_COUNT => Register::Double(n),
        "bit" if (64..128).contains(&n) => Register::Bit(n),
        _ => return None,
    };
    Some((side, register))
}

fn register_variable(register: Register) -> Variable {
    match register {
        Register::Int(n) | Register::Double(n) => {
            let data_type = if matches!(register, Register::Int(_)) {
                T::Int32
            } else {
                T::Double
            };
            if n < 24 {
                Variable::since(data_type, Minor(4), Always)
            } else {
                Variable::since(data_type, Minor(9), Minor(3))
            }
        }
        Register::Bit(_) => Variable::since(T::Bool, Minor(9), Minor(3)),
    }
}

/// The output variable `name` (any version), if the table has it. Input registers and bit
/// words can be read back as outputs too.
pub fn output_variable(name: &str) -> Option<Variable> {
    if let Some((_, register)) = parse_register(name) {
        return Some(register_variable(register));
    }
    OUTPUTS.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
}

/// The input variable `name` (any version), if the table has it.
pub fn input_variable(name: &str) -> Option<Variable> {
    if let Some((side, register)) = parse_register(name) {
        return (side == Side::Input).then(|| register_variable(register));
    }
    INPUTS.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
}

/// The type of output `name` on a controller of `version`, `None` where it lacks it.
pub fn output_type(name: &str, version: &ControllerVersion) -> Option<DataType> {
    output_variable(name)
        .filter(|v| v.available_on(version))
        .map(|v| v.data_type)
}

/// The type of input `name` on a controller of `version`, `None` where it lacks it.
pub fn input_type(name: &str, version: &ControllerVersion) -> Option<DataType> {
    input_variable(name)
        .filter(|v| v.available_on(version))
        .map(|v| v.data_type)
}

/// The names of every non-register output variable (for tests and tools).
pub fn output_names() -> impl Iterator<Item = &'static str> {
    OUTPUTS.iter().map(|(n, _)| *n)
}

/// The 37 outputs SDU's ur_rtde `RTDEReceiveInterface` (1.6) always asks for; it then adds
/// `payload`, `payload_cog`, `payload_inertia`, `ft_raw_wrench` (5.9+),
/// `actual_current_as_torque` (5.23+) and the output registers 2 and 12..=19 (or 26 and
/// 36..=43 in its upper-range mode), 57 names on a 3.15 controller.
pub const UR_RTDE_RECEIVE_BASE: [&str; 37] = [
    "timestamp",
    "target_q",
    "target_qd",
    "target_qdd",
    "target_current",
    "target_moment",
    "actual_q",
    "actual_qd",
    "actual_current",
    "joint_control_output",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "actual_TCP_force",
    "target_TCP_pose",
    "target_TCP_speed",
    "actual_digital_input_bits",
    "joint_temperatures",
    "actual_execution_time",
    "robot_mode",
    "joint_mode",
    "safety_mode",
    "actual_tool_accelerometer",
    "speed_scaling",
    "target_speed_fraction",
    "actual_momentum",
    "actual_main_voltage",
    "actual_robot_voltage",
    "actual_robot_current",
    "actual_joint_voltage",
    "actual_digital_output_bits",
    "runtime_state",
    "standard_analog_input0",
    "standard_analog_input1",
    "standard_analog_output0",
    "standard_analog_output1",
    "robot_status_bits",
    "safety_status_bits",
];

/// The full list ur_rtde's `RTDEReceiveInterface` asks a controller of `version` for, in
/// its order (`upper_range`: its `use_upper_range_registers` flag).
pub fn ur_rtde_receive_names(version: &ControllerVersion, upper_range: bool) -> Vec<String> {
    let mut names: Vec<String> = UR_RTDE_RECEIVE_BASE
        .iter()
        .map(|s| (*s).to_owned())
        .collect();
    let (major, minor) = (version.major, version.minor);
    if major == 5 && minor >= 9 {
        names.push("ft_raw_wrench".into());
    }
    if (major == 3 && minor >= 11) || (major == 5 && minor >= 5) {
        names.push("payload".into());
        names.push("payload_cog".into());
    }
    if (major == 3 && minor >= 15) || (major == 5 && minor >= 11) {
        names.push("payload_inertia".into());
    }
    if major == 5 && minor >= 23 {
        names.push("actual_current_as_torque".into());
    }
    let offset = if upper_range { 24 } else { 0 };
    names.push(format!("output_int_register_{}", offset + 2));
    for i in 12..=19 {
        names.push(format!("output_int_register_{}", offset + i));
    }
    for i in 12..=19 {
        names.push(format!("output_double_register_{}", offset + i));
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    const CB3: ControllerVersion = ControllerVersion::new(3, 15, 8, 106_339);
    const E_SERIES: ControllerVersion = ControllerVersion::new(5, 11, 6, 108_249);

    #[test]
    fn the_real_controllers_types() {
        let cases = [
            ("timestamp", T::Double),
            ("actual_q", T::Vector6d),
            ("actual_qd", T::Vector6d),
            ("target_q", T::Vector6d),
            ("target_qd", T::Vector6d),
            ("actual_TCP_pose", T::Vector6d),
            ("robot_mode", T::Int32),
            ("safety_mode", T::Int32),
            ("runtime_state", T::Uint32),
            ("speed_scaling", T::Double),
            ("joint_mode", T::Vector6Int32),
            ("actual_tool_accelerometer", T::Vector3d),
            ("payload_cog", T::Vector3d),
            ("payload_inertia", T::Vector6d),
            ("elbow_position", T::Vector3d),
            ("elbow_velocity", T::Vector3d),
            ("actual_digital_input_bits", T::Uint64),
            ("robot_status_bits", T::Uint32),
            ("output_int_register_2", T::Int32),
            ("output_double_register_19", T::Double),
            ("input_int_register_42", T::Int32),
            ("input_double_register_47", T::Double),
            ("output_bit_register_64", T::Bool),
        ];
        for (name, t) in cases {
            assert_eq!(output_type(name, &E_SERIES), Some(t), "{name}");
        }
        assert_eq!(input_type("input_int_register_42", &CB3), Some(T::Int32));
        assert_eq!(input_type("speed_slider_fraction", &CB3), Some(T::Double));
        assert_eq!(input_type("standard_digital_output", &CB3), Some(T::Uint8));
        assert_eq!(input_type("output_int_register_0", &CB3), None);
        assert_eq!(input_type("actual_q", &CB3), None);
    }

    #[test]
    fn versions_gate_the_newer_variables() {
        let old = ControllerVersion::new(3, 14, 0, 0);
        assert_eq!(output_type("payload_inertia", &old), None);
        assert_eq!(output_type("payload_inertia", &CB3), Some(T::Vector6d));
        assert_eq!(output_type("ft_raw_wrench", &CB3), None);
        assert_eq!(output_type("ft_raw_wrench", &E_SERIES), Some(T::Vector6d));
        assert_eq!(output_type("actual_current_as_torque", &E_SERIES), None);
        let newest = ControllerVersion::new(5, 23, 0, 0);
        assert_eq!(
            output_type("actual_current_as_torque", &newest),
            Some(T::Vector6d)
        );
        let old_registers = ControllerVersion::new(3, 8, 0, 0);
        assert_eq!(
            output_type("output_int_register_2", &old_registers),
            Some(T::Int32)
        );
        assert_eq!(output_type("output_int_register_42", &old_registers), None);
    }

    #[test]
    fn register_names_parse_strictly() {
        assert_eq!(
            parse_register("input_int_register_42"),
            Some((Side::Input, Register::Int(42)))
        );
        assert_eq!(
            parse_register("output_double_register_0"),
            Some((Side::Output, Register::Double(0)))
        );
        for bad in [
            "input_int_register_48",
            "input_int_register_",
            "input_int_register_042",
            "input_int_register_-1",
            "input_float_register_1",
            "input_bit_register_63",
            "input_bit_register_128",
            "in_int_register_1",
            "input_int_register_1 ",
        ] {
            assert_eq!(parse_register(bad), None, "{bad}");
        }
    }

    #[test]
    fn every_name_ur_rtde_asks_for_is_served() {
        let names = ur_rtde_receive_names(&CB3, false);
        assert_eq!(names.len(), 57);
        for name in &names {
            assert!(output_type(name, &CB3).is_some(), "{name} on {CB3}");
        }
        let names = ur_rtde_receive_names(&E_SERIES, true);
        assert_eq!(names.len(), 58);
        for name in &names {
            assert!(
                output_type(name, &E_SERIES).is_some(),
                "{name} on {E_SERIES}"
            );
        }
    }
}
