//! RTDE, UR's Real-Time Data Exchange (TCP port 30004), protocol version 2: the codec and a
//! client.

pub(crate) use client::connect_tcp;
pub use client::{RTDE_PORT, RtdeClient, RtdeConfig, RtdeStream, Sample};
pub use framing::{DEFAULT_MAX_PACKAGE_LEN, Fill, PackageBuffer};
pub use protocol::{
    ClientMessage, ControllerMessage, ControllerVersion, FieldType, HEADER_LEN, MAX_PACKAGE_LEN,
    PROTOCOL_VERSION, PackageType, RawPackage, SetupReply, TextMessage, WarningLevel,
    decode_header, decode_package, encode_package, split_list,
};
pub use recipe::Recipe;
pub use types::{ByteReader, DataType, Value};
pub use variables::{
    REGISTER_COUNT, Register, Side, Since, UR_RTDE_RECEIVE_BASE, Variable, input_type,
    input_variable, output_names, output_type, output_variable, parse_register,
    ur_rtde_receive_names,
};

mod client;
mod framing;
mod protocol;
mod recipe;
mod types;
mod variables;
