//! SDO request/response and EMCY decoders on arbitrary frames: must never
//! panic; what decodes must re-encode to a frame that decodes the same.
#![no_main]

use firmware_protocol::can::{CanFrame, Emcy};
use firmware_protocol::sdo::{SdoRequest, SdoResponse};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 12 {
        return;
    }
    let mut d = [0u8; 8];
    d.copy_from_slice(&data[4..12]);
    let f = CanFrame {
        id: u16::from_le_bytes([data[0], data[1]]),
        rtr: data[2] & 1 != 0,
        len: data[3],
        data: d,
    };
    if let Ok((node, req)) = SdoRequest::decode(&f) {
        assert_eq!(
            SdoRequest::decode(&req.encode(node).unwrap()).unwrap(),
            (node, req)
        );
        if let SdoRequest::Abort { code, .. } = req {
            let _ = code.description();
            let _ = code.to_string();
        }
    }
    if let Ok((node, resp)) = SdoResponse::decode(&f) {
        assert_eq!(
            SdoResponse::decode(&resp.encode(node).unwrap()).unwrap(),
            (node, resp)
        );
        let _ = resp.answers(&SdoRequest::read(resp.addr().index, resp.addr().sub));
    }
    if let Ok(e) = Emcy::decode(&f) {
        let g = e.encode().unwrap();
        assert_eq!((g.id, g.data()), (f.id, f.data()));
        let _ = e.class();
    }
});
