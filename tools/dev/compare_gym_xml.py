"""Does the Hopper/Walker2d model the ATLA victims were trained on differ from ours?

gym 0.2x shipped hopper.xml and walker2d.xml in global coordinates, which MuJoCo ≥ 2.3.4
refuses; gymnasium 1.4 (what plant_sim loads) ships a rewrite in local coordinates. This
loads the old files in MuJoCo 2.3.3 (the last release that reads them), saves them in local
coordinates, and compares every compiled quantity that shapes the dynamics with gymnasium
1.4's files compiled by MuJoCo 3.17. Issue 40 item 6 (the Hopper victims' low clean reward).

    python3 -m pip download gym==0.26.2 --no-deps -d /tmp/gymsrc && tar xzf /tmp/gymsrc/gym-0.26.2.tar.gz -C /tmp/gymsrc
    python3 -m pip install --target /tmp/mj233 mujoco==2.3.3
    PYTHONPATH=/tmp/mj233 python3 tools/dev/compare_gym_xml.py convert /tmp/gymsrc/gym-0.26.2 /tmp/old
    .deps/venv/bin/python tools/dev/compare_gym_xml.py compare /tmp/old
"""

import os
import sys

import mujoco
import numpy as np

FIELDS = ["body_mass", "body_inertia", "body_pos", "body_ipos", "body_quat", "body_iquat", "geom_size",
          "geom_pos", "geom_quat", "geom_friction", "jnt_pos", "jnt_axis", "jnt_range", "dof_damping",
          "dof_armature", "dof_frictionloss", "actuator_gear", "actuator_ctrlrange", "actuator_gainprm",
          "actuator_biasprm", "geom_solref", "geom_solimp", "geom_margin", "geom_condim", "geom_contype",
          "geom_conaffinity", "jnt_solref", "jnt_solimp", "jnt_limited"]
OPTIONS = ["timestep", "integrator", "solver", "iterations", "tolerance", "cone", "impratio", "gravity"]
MODELS = ["hopper", "walker2d"]


def main():
    if sys.argv[1] == "convert":
        gym, out = sys.argv[2], sys.argv[3]
        os.makedirs(out, exist_ok=True)
        for name in MODELS:
            model = mujoco.MjModel.from_xml_path(f"{gym}/gym/envs/mujoco/assets/{name}.xml")
            mujoco.mj_saveLastXML(f"{out}/{name}.xml", model)
        print(f"converted with MuJoCo {mujoco.__version__} into {out}")
        return
    import gymnasium
    ours = os.path.join(os.path.dirname(gymnasium.__file__), "envs/mujoco/assets")
    for name in MODELS:
        a = mujoco.MjModel.from_xml_path(f"{ours}/{name}.xml")
        b = mujoco.MjModel.from_xml_path(f"{sys.argv[2]}/{name}.xml")
        for o in OPTIONS:
            print(f"{name}: opt.{o} {getattr(a.opt, o)} / {getattr(b.opt, o)}")
        for f in FIELDS:
            x, y = getattr(a, f), getattr(b, f)
            x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            diff = "shape differs" if x.shape != y.shape else f"{np.max(np.abs(x - y)) if x.size else 0.0:.3g}"
            print(f"  {f}: max |gymnasium 1.4 − gym 0.26| = {diff}")


if __name__ == "__main__":
    main()
