"""Honest starting estimates (issue 42.4): an estimate the plant file's [estimate] start does not
name starts at the controller's model value, never at the truth; a URDF arm's model has no
payload, so every payload parameter starts at zero."""
import numpy as np
import pytest

import runtime
from codegen.plant import config
from runtime.simulation.controller import initial_state
from runtime.simulation.prepare import start_values


def test_a_urdf_arms_payload_starts_at_zero_and_named_starts_are_kept(tmp_path):
    cfg = config.load("panda_elastic")
    params = {**cfg.parameters}
    start = start_values(cfg, params)
    payload = [p for p in cfg.model["unknown"] if p.startswith("payload_")]
    assert len(payload) == 10 and params["payload_mcz"] != 0.0
    assert all(start[p] == 0.0 for p in payload)
    assert all(start[p] == params[p] for p in params if p not in payload)
    text = (config.CONFIG_DIR / "panda_elastic.toml").read_text().replace(
        "start = { payload_m = 0.0 }", "start = { payload_m = 0.5, payload_mcz = 0.05 }")
    (tmp_path / "p.toml").write_text(text)
    cfg2 = config.load(str(tmp_path / "p.toml"))
    s2 = start_values(cfg2, dict(cfg2.parameters))
    assert s2["payload_m"] == 0.5 and s2["payload_mcz"] == 0.05 and s2["payload_Ixx"] == 0.0


@pytest.mark.slow                   # builds the URDF rr_elastic's library
def test_the_adaptive_run_starts_its_payload_estimates_at_zero():
    from conftest import ROOT
    plant = str(ROOT / "tests" / "data" / "rr_elastic_urdf.toml")
    s = runtime.prepare(plant, "exact", True)
    p_hat0 = s.signature.x.get(initial_state(s), "p_hat")
    truth = np.array(s.p_true)
    assert np.any(truth != 0) and np.all(p_hat0 == 0.0), (p_hat0, truth)


def test_an_energy_plants_unknown_parameters_start_at_its_files_values():
    """The thesis's plants: the flexible TR-robot's m_e1 from its [estimate] start (0), the rest
    from the file (the model's values): the headline numbers stay."""
    cfg = config.load("flexible_tr")
    start = start_values(cfg, dict(cfg.parameters))
    assert start["m_e1"] == 0.0 and start["m_e2"] == cfg.parameters["m_e2"]
