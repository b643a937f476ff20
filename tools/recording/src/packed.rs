//! Packed repeated doubles for the `zo.*` messages.

use foxglove::protobuf::ProtobufField;
use prost::bytes::BufMut;

/// Repeated doubles written packed — one tag and a length, then the values — as proto3
/// encodes them by default, where the SDK's `Vec<f64>` writes a tag before every value (the
/// schema is the same `repeated double`; every protobuf reader takes either form).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Packed(pub Vec<f64>);

impl ProtobufField for Packed {
    fn field_type() -> prost_types::field_descriptor_proto::Type {
        f64::field_type()
    }

    fn wire_type() -> u32 {
        prost::encoding::WireType::LengthDelimited as u32
    }

    fn write_tagged(&self, field_number: u32, buf: &mut impl BufMut) {
        // An empty repeated field is absent, as in the unpacked form.
        if !self.0.is_empty() {
            foxglove::protobuf::encode_varint(u64::from((field_number << 3) | Self::wire_type()), buf);
            self.write(buf);
        }
    }

    fn write(&self, buf: &mut impl BufMut) {
        foxglove::protobuf::encode_varint(8 * self.0.len() as u64, buf);
        for v in &self.0 {
            buf.put_f64_le(*v);
        }
    }

    fn repeating() -> bool {
        true
    }

    fn encoded_len(&self) -> usize {
        let n = 8 * self.0.len();
        foxglove::protobuf::encoded_len_varint(n as u64) + n
    }

    fn encoded_len_tagged(&self, field_number: u32) -> usize {
        if self.0.is_empty() {
            return 0;
        }
        foxglove::protobuf::encoded_len_varint(u64::from((field_number << 3) | Self::wire_type())) + self.encoded_len()
    }
}

#[cfg(test)]
mod tests {
    use foxglove::Encode;
    use prost::Message;

    use crate::messages::{Observation, Packed};

    /// The schema's reading of `/adversary/observation`, by prost (which reads packed and
    /// unpacked repeated fields alike).
    #[derive(Clone, PartialEq, prost::Message)]
    struct Read {
        #[prost(uint64, tag = "1")]
        seq: u64,
        #[prost(double, repeated, tag = "2")]
        z: Vec<f64>,
        #[prost(double, repeated, tag = "3")]
        delta: Vec<f64>,
        #[prost(double, tag = "4")]
        delta_inf_norm: f64,
    }

    #[test]
    fn packed_doubles_read_back_exactly_and_take_one_tag_per_field() {
        let z = vec![0.5, -1.25, f64::MIN_POSITIVE, 1e300, -0.0];
        let message = Observation { seq: 7, z: Packed(z.clone()), delta: Packed(vec![]), delta_inf_norm: 0.075 };
        let mut buf = Vec::new();
        message.encode(&mut buf).unwrap();
        assert_eq!(Some(buf.len()), message.encoded_len(), "the length estimate is exact");
        let read = Read::decode(&buf[..]).unwrap();
        assert_eq!(read.seq, 7);
        assert_eq!(
            read.z.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            z.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert!(read.delta.is_empty(), "an empty field is absent");
        assert_eq!(read.delta_inf_norm, 0.075);
        // seq (2 bytes), z (tag, length, 5 × 8), delta_inf_norm (tag, 8): prost's own packed encoding.
        assert_eq!(buf.len(), 2 + 2 + 40 + 9);
        assert_eq!(buf, Read { seq: 7, z, delta: vec![], delta_inf_norm: 0.075 }.encode_to_vec());
    }
}
