"""The graph's IMU noise model against what the simulator writes for its IMU (metadata.yaml).

The factor graph is only consistent if its densities are at least the simulated ones (a graph
tighter than its sensor is over-confident) and not so much looser that the IMU stops counting.
Each number of ``graphs.config.GraphConfig`` (datasheet units) is compared with the simulator's
``ImuNoiseConfig`` (the values ``hybrid simulate`` writes to ``metadata.yaml``, converted once
here), and with the shipped checkpoint's turn-on gyro bias prior.
"""
from __future__ import annotations

import math

import pytest

from graphs.config import GraphConfig
from hybrid.constants import GRAVITY_MPS2
from hybrid.sim.config import ImuNoiseConfig

DEG = math.pi / 180.0
SIM = ImuNoiseConfig()
CFG = GraphConfig()

PAIRS = {
    # name: (graph value, simulator value, both in the graph's units)
    "gyro white noise [rad/s/sqrt(Hz)]": (CFG.gyro_noise_density, SIM.gyro_noise_density_dps_rthz * DEG),
    "gyro bias random walk [rad/s^2/sqrt(Hz)]": (CFG.gyro_bias_random_walk, SIM.gyro_bias_rw_dps_rts * DEG),
    "accel white noise [m/s^2/sqrt(Hz)]": (CFG.accel_noise_density, SIM.accel_noise_density_ug_rthz * 1e-6 * GRAVITY_MPS2),
    "accel bias random walk [m/s^3/sqrt(Hz)]": (CFG.accel_bias_random_walk, SIM.accel_bias_rw_mps2_rts),
    "accel turn-on bias [m/s^2]": (CFG.prior_acc_bias_sigma_mps2, SIM.accel_bias_init_mg * 1e-3 * GRAVITY_MPS2),
}


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_graph_density_is_the_simulators_within_a_factor(name):
    graph, sim = PAIRS[name]
    # never tighter than the sensor; at most 2.5x looser (turn-on bias: the prior is a datasheet
    # class, the +-20 mg of a BMI088, wider than the simulated 5 mg draw)
    assert sim <= graph * 1.001, (name, graph, sim)
    assert graph <= 2.5 * sim, (name, graph, sim)


def test_shipped_checkpoint_gyro_bias_prior_is_the_simulated_turn_on_bias():
    from hybrid.checkpoint import load_checkpoint
    from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT

    cfg = load_checkpoint(DEFAULT_CHECKPOINT).config.graph
    sim = SIM.gyro_bias_init_dps * DEG
    assert sim <= cfg.prior_gyro_bias_sigma_rps <= 1.5 * sim, (cfg.prior_gyro_bias_sigma_rps, sim)
