"""Train and save the arm model the C++ control loop uses (examples/cpp/control_loop.cpp).

The 6-DOF Puma 560 pose model of the book (Table 8.2): a 3^6 Chebyshev PSOM learned from
the 729 joint configurations of its lattice and the pose (position, approach and normal
vectors) the forward kinematics gives there; components q1..q6 (joint angles, rad) and
rx, ry, rz (mm), ax, ay, az, nx, ny, nz.

The model's metadata carries the arm's kinematics (standard Denavit-Hartenberg, lengths in
mm like the model's positions), so that the C++ program can make exact goal frames and
refine the PSOM's answer on the arm itself, with nothing but the model file.

Run: ``python examples/cpp/make_model.py [PATH]`` (default puma_pose.npz).
"""

from __future__ import annotations

import sys

import numpy as np

import psom
from psom.tasks.puma import inverse_6dof_problem


def main(path: str = "puma_pose.npz") -> None:
    model, problem = inverse_6dof_problem(3, "chebyshev")
    chain = problem.chain
    mm = 1000.0  # the model's positions are in mm, the chain's lengths in m
    model.metadata = {
        "task": "Puma 560 6-DOF pose, Table 8.2",
        "units": "rad, mm",
        "joints": list(problem.angle_names),
        "pose": list(problem.feature_names),
        "robot": {"convention": "standard DH",
                  "a": (mm * chain.a).tolist(), "d": (mm * chain.d).tolist(),
                  "alpha": np.asarray(chain.alpha).tolist(),
                  "offset": np.asarray(chain.offset).tolist(),
                  "tool_lz": mm * float(chain.tool_lz),
                  # the refinement's joint limits: a full turn per joint (the PSOM picks
                  # the arm configuration, its domain is where it was trained)
                  "qlim": [[-np.pi] * chain.n, [np.pi] * chain.n]},
    }
    psom.save(model, path)
    print(f"saved {path}: {model.shape} lattice, components {', '.join(model.names)}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
