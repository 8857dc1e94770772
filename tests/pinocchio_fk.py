"""Forward kinematics and Jacobians from Pinocchio, the independent oracle for dexmouse-kinematics.

Usage: pinocchio_fk.py REQUEST.json RESPONSE.json
REQUEST: {"urdf": path, "tip": frame name, "q": [[q1, ..., qn], ...]} with one angle per joint (continuous joints
too: Pinocchio stores those as cos/sin, which this script fills in).
RESPONSE: [{"p": [x, y, z], "R": [9 values, row-major], "J": [6 * n values, row-major, LOCAL_WORLD_ALIGNED]}, ...]
"""
import json
import math
import sys

import numpy as np
import pinocchio as pin


def main() -> None:
    request = json.load(open(sys.argv[1]))
    model = pin.buildModelFromUrdf(request["urdf"])
    data = model.createData()
    frame = model.getFrameId(request["tip"])
    if frame >= model.nframes:
        sys.exit(f"no frame {request['tip']!r} in the model")
    out = []
    for angles in request["q"]:
        if len(angles) != model.nv:
            sys.exit(f"{len(angles)} angles for a model with nv = {model.nv}")
        q = pin.neutral(model)
        for joint in model.joints[1:]:
            a = angles[joint.idx_v]
            if joint.nq == 2:  # continuous: (cos, sin)
                q[joint.idx_q] = math.cos(a)
                q[joint.idx_q + 1] = math.sin(a)
            else:
                q[joint.idx_q] = a
        pin.framesForwardKinematics(model, data, q)
        pose = data.oMf[frame]
        jac = pin.computeFrameJacobian(model, data, q, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        out.append({
            "p": pose.translation.tolist(),
            "R": np.asarray(pose.rotation).reshape(-1).tolist(),
            "J": np.asarray(jac).reshape(-1).tolist(),
        })
    json.dump(out, open(sys.argv[2], "w"))


if __name__ == "__main__":
    main()
