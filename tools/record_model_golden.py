# SPDX-License-Identifier: Apache-2.0
"""
Record a model's fixed-bend outputs on seeded random inputs, for the bit-for-bit test.

``python tools/record_model_golden.py MODEL_PY OUTPUT_NPZ`` imports the ``model.py`` at
MODEL_PY (for example ``git show 2ebac4e:ujoint_ros/model.py > /tmp/model.py``, the model
before the moving bend) and writes, for the inputs of :func:`golden_inputs`, every field of
``CardanJoint.solve`` on floats and on arrays and of ``output_state``. ``test/
test_model_moving_bend.py`` checks that today's model, given no bend angle, returns exactly
these numbers.
"""

import importlib.util
import sys

import numpy as np

COUNT = 24
#: Samples of each joint's array call (the block path).
ARRAY = 4
FIELDS = ('cross_roll', 'cross_quaternion', 'output_angle', 'output_speed',
          'output_acceleration', 'body_rate', 'body_acceleration', 'cross_moment',
          'kinetic_energy', 'output_torque', 'input_shaft_moment', 'output_shaft_moment')


def golden_inputs():
    """Return seeded joints and inputs: (shaft_angle, yoke_phase, inertia, phi1, w1, e1, t1)."""
    rng = np.random.default_rng(190)
    s = rng.uniform(0.01, 1.0, (COUNT, 3))
    inertia = np.stack([s[:, 1] + s[:, 2], s[:, 0] + s[:, 2], s[:, 0] + s[:, 1]], axis=-1)
    return (rng.uniform(0.0, 1.45, COUNT), rng.uniform(-3.2, 3.2, COUNT), inertia,
            rng.uniform(-40.0, 40.0, COUNT), rng.uniform(-30.0, 30.0, COUNT),
            rng.uniform(-300.0, 300.0, COUNT), rng.uniform(-50.0, 50.0, COUNT))


def record(model):
    """Return {name: array} of the model's outputs on :func:`golden_inputs`."""
    a, beta, inertia, phi1, w1, e1, t1 = golden_inputs()
    result = {}
    for n in range(COUNT):
        joint = model.CardanJoint(float(a[n]), float(beta[n]), tuple(inertia[n]))
        args = (float(phi1[n]), float(w1[n]), float(e1[n]))
        one = joint.solve(*args, float(t1[n]), check=False)
        bare = joint.solve(*args)
        state = joint.output_state(*args, float(t1[n]))
        taken = np.arange(n, n + ARRAY) % COUNT
        array = joint.solve(phi1[taken], w1[taken], e1[taken], t1[taken])   # the block path
        for field in FIELDS:
            result.setdefault(f'float_{field}', []).append(np.ravel(getattr(one, field)))
            result.setdefault(f'array_{field}', []).append(np.ravel(getattr(array, field)))
            value = getattr(bare, field)
            if value is not None:
                result.setdefault(f'bare_{field}', []).append(np.ravel(value))
        result.setdefault('state', []).append(np.array(state, dtype=float))
    return {k: np.array(v) for k, v in result.items()}


def main(argv):
    """Import the model at argv[1], write its outputs to argv[2]."""
    spec = importlib.util.spec_from_file_location('recorded_model', argv[1])
    model = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(model)
    np.savez_compressed(argv[2], **record(model))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
