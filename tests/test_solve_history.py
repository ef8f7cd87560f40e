"""``SolveResult.clearance``: the clearance at every configuration of a solve, as re-measured."""

from __future__ import annotations

import numpy as np

import smoothik as sik
from smoothik.geometry import ObstacleBatch
from smoothik.observers import ObserverSet, observe_at


def test_clearance_history_is_the_measured_clearance_of_each_configuration(chain15):
    ik = sik.IK(chain15, mode="progressive", max_joint_step=0.1)
    levels = [sik.Level([sik.PositionTask("tip", [0.15, 0.30, 0.0], max_step=0.02)]),
              sik.Level([sik.PostureTask(np.zeros(chain15.nq), gain=0.05)])]
    ball = sik.Sphere([0.42, 0.636, 0.0], radius=0.15, zone=0.20)
    observers = [sik.Observer(f"link_{k}", sik.Sphere([0.05, 0, 0], 0.04)) for k in range(1, 16)]
    result = ik.solve(np.full(chain15.nq, 0.08), levels, [ball], observers, max_iterations=60)
    assert len(result.clearance) == len(result.trajectory) == result.iterations + 1
    oset, batch = ObserverSet.from_observers(chain15, observers), ObstacleBatch([ball])
    measured = [observe_at(oset, chain15, q, batch).min_clearance() for q in result.trajectory]
    np.testing.assert_allclose(result.clearance, measured, rtol=0, atol=1e-12)
    assert result.min_clearance == min(measured)
    # The chain folds toward the sphere: the history is not constant, and it stays out.
    assert max(measured) - min(measured) > 0.05 and result.min_clearance > 0.0


def test_no_observers_means_an_infinite_clearance(chain15):
    ik = sik.IK(chain15, mode="none")
    result = ik.solve(chain15.q0, [sik.Level(sik.PositionTask("tip", [0.5, 0.5, 0.0]))],
                      max_iterations=3)
    assert result.clearance == (float("inf"),) * (result.iterations + 1)
    assert result.min_clearance == float("inf")
