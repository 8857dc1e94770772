"""Pinocchio's standard CLIK loop (examples/inverse-kinematics.py) on the targets of benches/ik.rs.

Usage: ik_pinocchio.py REQUEST.json RESPONSE.json
REQUEST: {"urdf", "tip", "cases": [{"seed": [...], "p": [3], "R": [9 row-major]}], "variants": [{"name", "dt", "damp"}]}
RESPONSE: {variant name: [{"q": [...] or null, "us": solve time, "it": iterations}]}
The loop is the documented one, with the end effector as a frame: err = log6(oMf⁻¹ · oMdes), J = −Jlog6(iMd⁻¹) · J_local,
v = −Jᵀ (J Jᵀ + damp I)⁻¹ err, q = integrate(q, v · DT), eps 1e-4, IT_MAX 1000.
"""
import json
import math
import sys
import time

import numpy as np
import pinocchio as pin

EPS = 1e-4
IT_MAX = 1000


def to_q(model, angles):
    q = pin.neutral(model)
    for joint in model.joints[1:]:
        a = angles[joint.idx_v]
        if joint.nq == 2:
            q[joint.idx_q], q[joint.idx_q + 1] = math.cos(a), math.sin(a)
        else:
            q[joint.idx_q] = a
    return q


def to_angles(model, q):
    out = [0.0] * model.nv
    for joint in model.joints[1:]:
        if joint.nq == 2:
            out[joint.idx_v] = math.atan2(q[joint.idx_q + 1], q[joint.idx_q])
        else:
            out[joint.idx_v] = float(q[joint.idx_q])
    return out


def clik(model, data, frame, q, target, dt, damp):
    for i in range(IT_MAX):
        pin.framesForwardKinematics(model, data, q)
        imd = data.oMf[frame].actInv(target)
        err = pin.log(imd).vector
        if np.linalg.norm(err) < EPS:
            return q, i, True
        J = pin.computeFrameJacobian(model, data, q, frame)
        J = -np.dot(pin.Jlog6(imd.inverse()), J)
        v = -J.T.dot(np.linalg.solve(J.dot(J.T) + damp * np.eye(6), err))
        q = pin.integrate(model, q, v * dt)
    return q, IT_MAX, False


def main():
    req = json.load(open(sys.argv[1]))
    model = pin.buildModelFromUrdf(req["urdf"])
    data = model.createData()
    frame = model.getFrameId(req["tip"])
    out = {}
    for variant in req["variants"]:
        results = []
        for case in req["cases"]:
            target = pin.SE3(np.array(case["R"]).reshape(3, 3), np.array(case["p"]))
            q0 = to_q(model, case["seed"])
            t0 = time.perf_counter()
            q, it, ok = clik(model, data, frame, q0, target, variant["dt"], variant["damp"])
            us = (time.perf_counter() - t0) * 1e6
            results.append({"q": to_angles(model, q) if ok else None, "us": us, "it": it})
        out[variant["name"]] = results
    json.dump(out, open(sys.argv[2], "w"))


if __name__ == "__main__":
    main()
