"""Examples in docs/ stay valid: the TLS / access-control zenoh config passes through unchanged."""

import json
from pathlib import Path

from planner.protocol.zenoh_config import zenoh_config

ROOT = Path(__file__).resolve().parent.parent


def test_tls_acl_example_passes_through_with_scouting_off() -> None:
    conf = zenoh_config(None, config_file=ROOT / "docs" / "zenoh-tls.json5")
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tls/router.example.org:7447"]
    assert json.loads(conf.get_json("transport/link/tls/enable_mtls")) is True
    assert json.loads(conf.get_json("access_control/enabled")) is True
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    override = zenoh_config(
        None, connect=["tls/127.0.0.1:7448"], config_file=ROOT / "docs" / "zenoh-tls.json5"
    )
    assert json.loads(override.get_json("connect/endpoints")) == ["tls/127.0.0.1:7448"]
