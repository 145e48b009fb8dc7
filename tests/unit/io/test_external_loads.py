"""Tests of the ExternalLoads XML reader."""

from __future__ import annotations

import numpy as np
import pytest

from kneetribo.errors import InputError
from kneetribo.io.external_loads import read_external_loads
from kneetribo.io.sto import read_sto, write_sto

XML = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <ExternalLoads>
    <objects>
      <ExternalForce name="right">
        <applied_to_body> calcn_r </applied_to_body>
        <force_identifier>ground_force_v</force_identifier>
        <point_identifier>ground_force_p</point_identifier>
        <torque_identifier>ground_torque_</torque_identifier>
      </ExternalForce>
      <ExternalForce name="off">
        <isDisabled>true</isDisabled>
        <applied_to_body>calcn_l</applied_to_body>
        <force_identifier>x</force_identifier><point_identifier>y</point_identifier>
      </ExternalForce>
    </objects>
    <datafile>grf.mot</datafile>
  </ExternalLoads>
</OpenSimDocument>
"""


def test_synthetic_file(tmp_path):
    path = tmp_path / "loads.xml"
    path.write_text(XML)
    spec = read_external_loads(path)
    assert [f.name for f in spec.forces] == ["right"]  # the disabled force is skipped
    force = spec.forces[0]
    assert force.applied_to_body == "calcn_r" and force.side == "right"
    assert force.force_expressed_in_body == "ground"  # OpenSim's default
    assert force.columns("force") == ("ground_force_vx", "ground_force_vy", "ground_force_vz")
    assert spec.datafile == tmp_path / "grf.mot"
    labels = [*force.columns("force"), *force.columns("point")]
    table = read_sto(write_sto(tmp_path / "grf.mot", np.array([0.0]), np.zeros((1, 6)), labels))
    with pytest.raises(InputError, match="ground_torque_x, ground_torque_y, ground_torque_z"):
        spec.check_against(table)


def test_missing_identifier_and_bad_xml(tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text(XML.replace("<force_identifier>ground_force_v</force_identifier>", ""))
    with pytest.raises(InputError, match="'right'.*force_identifier"):
        read_external_loads(path)
    path.write_text("<ExternalLoads><objects>")
    with pytest.raises(InputError, match=r"bad\.xml:1: not a well-formed XML"):
        read_external_loads(path)


def test_real_files(shared_data):
    dm = read_external_loads(
        shared_data / "grand-challenge-dm/motion/DM_ngait_og1_external_loads.xml"
    )
    assert [(f.name, f.applied_to_body) for f in dm.forces] == [
        ("FP1", "calcn_r"),
        ("FP2", "calcn_l"),
        ("FP3", "calcn_l"),
    ]
    dm.check_against(read_sto(dm.datafile))
    s01 = read_external_loads(shared_data / "opensim-models/subject01/subject01_walk1_grf.xml")
    assert [f.force_identifier for f in s01.forces] == ["ground_force_v", "1_ground_force_v"]
    s01.check_against(read_sto(s01.datafile))
