# SPDX-License-Identifier: Apache-2.0
"""
A Cardan joint with a moving bend simulated by MuJoCo, against the closed-form model.

The simulation knows nothing of the model's formulas: an input shaft on a hinge about ``z``
(the base ``x3``), the cross on a hinge about the input-yoke pin, a housing on a hinge about
``x`` (the base ``x1``) servoed to follow alpha(t), the output shaft on a hinge about the
housing's ``z`` (the output axis ``d``), and a ``connect`` equality that holds the output
yoke's pin end on the cross's ``z`` axis (the output-yoke pin): the loop closes through the
constraint alone. The cross is massive and asymmetric; a motor drives the input, a damper
and the output shaft's inertia load the output. The model is fed what the simulation did:
the input angle, speed and acceleration, the input torque (the motor's less the input shaft's
own inertia), and alpha, alpha-dot, alpha-double-dot of the housing's hinge.

Compared, each relative to its largest magnitude over the run: the cross quaternion (up to
sign), the output angle and speed (the output hinge's position and velocity), the cross's
body rate, and from the constraint forces T2 (the connect's generalized force on the output
hinge), the moment the joint applies to the output shaft (the connect's force times its
anchor) and to the input shaft (the cross's Euler equation in the base frame, with MuJoCo's
Jacobians, less the output yoke's moment). MuJoCo's constraints are soft; the constraint
force compared is solved as a hard one from the same model (:func:`hard_constraint`), while
the motion is MuJoCo's own (the connect holds to 1e-10 of the pin radius).

``python tools/mujoco_moving_bend.py --duration 20`` prints the errors; the test suite runs a
short simulation through :func:`simulate` and :func:`compare`.
"""

import argparse
import math
from pathlib import Path
import sys

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ujoint_ros.model import CardanJoint  # noqa: E402

#: Nominal bend (rad), its swing (rad) and its frequency (Hz): 25 +- 10 deg at 0.7 Hz.
NOMINAL, SWING, FREQUENCY = math.radians(25.0), math.radians(10.0), 0.7
#: Principal inertias of the cross (kg*m^2) about its x1 (input pin), x2, x3 (output pin).
CROSS_INERTIA = (2.0e-3, 3.5e-3, 2.6e-3)
#: The input and output shafts' inertias about their own axes (kg*m^2).
INPUT_INERTIA, OUTPUT_INERTIA = 1.0e-3, 4.0e-3
#: Output damping (N*m*s/rad): the load.
OUTPUT_DAMPING = 0.02
#: Radius of the pin end where the connect equality holds the output yoke (m).
PIN_RADIUS = 0.05
TIMESTEP = 1e-4


def bend_target(t):
    """Return the housing servo's target alpha(t) (rad) and its rate (rad/s)."""
    w = 2.0 * math.pi * FREQUENCY
    return NOMINAL + SWING * math.sin(w * t), SWING * w * math.cos(w * t)


def input_motor_torque(t):
    """Return the motor's torque on the input shaft (N*m)."""
    return 0.4 + 0.3 * math.sin(2.0 * t) + 0.1 * math.cos(7.0 * t)


def _quat_x(angle):
    return f'{math.cos(0.5 * angle)!r} {math.sin(0.5 * angle)!r} 0 0'


def model_xml():
    """Return the MJCF of the joint at its assembly position: theta = 0, alpha = NOMINAL."""
    gamma0 = 0.5 * math.pi - NOMINAL    # the cross's roll at theta = 0 (tan a tan g cos th = 1)
    i1, i2, i3 = CROSS_INERTIA
    return f"""
<mujoco model="cardan_moving_bend">
  <option timestep="{TIMESTEP}" gravity="0 0 0" integrator="RK4" solver="Newton"
          iterations="200" tolerance="1e-14">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="input">
      <joint name="input" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="1"
                diaginertia="{INPUT_INERTIA} {INPUT_INERTIA} {INPUT_INERTIA}"/>
      <body name="cross" quat="{_quat_x(gamma0)}">
        <joint name="cross" type="hinge" axis="1 0 0"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="{i1} {i2} {i3}"/>
      </body>
    </body>
    <body name="housing" quat="{_quat_x(-NOMINAL)}">
      <joint name="housing" type="hinge" axis="-1 0 0"/>
      <inertial pos="0 0 0" mass="2" diaginertia="0.05 0.05 0.05"/>
      <body name="output">
        <joint name="output" type="hinge" axis="0 0 1" damping="{OUTPUT_DAMPING}"/>
        <inertial pos="0 0 0" mass="1"
                  diaginertia="{OUTPUT_INERTIA} {OUTPUT_INERTIA} {OUTPUT_INERTIA}"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect body1="output" body2="cross" anchor="0 {-PIN_RADIUS} 0"
             solref="0.0005 1" solimp="0.9999 0.99999 0.0001"/>
  </equality>
  <actuator>
    <motor name="input" joint="input"/>
    <position name="housing" joint="housing" kp="2000" kv="100"/>
  </actuator>
</mujoco>
"""


def hard_constraint(model, data, cross_id, output_id):
    """
    Return the accelerations and the connect's force of the loop as a hard constraint.

    MuJoCo's constraints are soft (its force is off by the regularisation, 1e-4 of it at the
    stiffest impedance), so the force is solved here from the same model's mass matrix, bias
    forces and constraint Jacobians: ``M qacc = tau + J^T f`` with ``J qacc + J' qvel = 0``,
    ``J`` the Jacobian of the output yoke's pin end less the cross's. Returns ``qacc``, the
    force ``f`` (N, world frame) on the output shaft at the pin end, and the pin end (m).
    """
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    tau = data.qfrc_actuator + data.qfrc_passive - data.qfrc_bias
    anchor = data.xpos[output_id] + data.xmat[output_id].reshape(3, 3) @ np.array(
        [0.0, -PIN_RADIUS, 0.0])
    jacobian, jacobian_dot = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for body, sign in ((output_id, 1.0), (cross_id, -1.0)):
        jacp, jacp_dot = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jacp, None, anchor, body)
        mujoco.mj_jacDot(model, data, jacp_dot, None, anchor, body)
        jacobian += sign * jacp
        jacobian_dot += sign * jacp_dot
    inverse_mass = np.linalg.inv(mass)
    # The radial row is zero (both bodies turn about the centre): pinv leaves its force 0.
    force = np.linalg.pinv(jacobian @ inverse_mass @ jacobian.T, rcond=1e-9) @ (
        -jacobian_dot @ data.qvel - jacobian @ inverse_mass @ tau)
    return inverse_mass @ (tau + jacobian.T @ force), force, anchor


def simulate(duration, every=20, initial_speed=2.0 * math.pi):
    """
    Run the simulation for ``duration`` s; return a dict of arrays sampled every ``every`` steps.

    Keys: ``t``; ``phi1``, ``omega1``, ``epsilon1``, ``torque1`` (the input);
    ``alpha``, ``alpha_rate``, ``alpha_acceleration`` (the housing's hinge, alpha - NOMINAL
    added back); ``output_angle``, ``output_speed``; ``quaternion`` (x, y, z, w), ``body_rate``
    (cross frame); ``output_torque``, ``output_shaft_moment``, ``input_shaft_moment`` (base).
    """
    model = mujoco.MjModel.from_xml_string(model_xml())
    data = mujoco.MjData(model)
    dof = {name: model.jnt_dofadr[model.joint(name).id] for name in
           ('input', 'cross', 'housing', 'output')}
    cross_id, output_id = model.body('cross').id, model.body('output').id
    data.qvel[dof['input']] = initial_speed
    # At theta = 0 the output speed f omega1 has f = cos a, and the cross's roll rate is
    # -alpha-dot: the connect then starts satisfied in velocity as well as in position.
    data.qvel[dof['housing']] = bend_target(0.0)[1]
    data.qvel[dof['output']] = initial_speed * math.cos(NOMINAL)
    data.qvel[dof['cross']] = -data.qvel[dof['housing']]
    samples = {}
    rate = np.zeros(6)
    steps = int(round(duration / TIMESTEP))
    for step in range(steps + 1):
        t = data.time
        target, _ = bend_target(t)
        data.ctrl[0] = input_motor_torque(t)
        data.ctrl[1] = target - NOMINAL
        mujoco.mj_forward(model, data)
        if step % every == 0 and step > 0:
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, cross_id, rate, 1)
            w, x, y, z = data.xquat[cross_id]
            qacc, force, anchor = hard_constraint(model, data, cross_id, output_id)
            # The connect's force on body1 (the output shaft) at its anchor: the moment the
            # joint applies to the output shaft, -MB. The cross's Euler equation in the base
            # frame, dL/dt = MA + MB, with its angular acceleration from the same qacc, gives
            # MA; the joint applies -MA to the input shaft.
            on_output = np.cross(anchor, force)
            jacr, jacr_dot = np.zeros((3, model.nv)), np.zeros((3, model.nv))
            mujoco.mj_jac(model, data, None, jacr, data.xipos[cross_id], cross_id)
            mujoco.mj_jacDot(model, data, None, jacr_dot, data.xipos[cross_id], cross_id)
            omega = jacr @ data.qvel
            omega_dot = jacr @ qacc + jacr_dot @ data.qvel
            frame = data.ximat[cross_id].reshape(3, 3)
            inertia = frame @ np.diag(model.body_inertia[cross_id]) @ frame.T
            input_yoke = inertia @ omega_dot + np.cross(omega, inertia @ omega) + on_output
            epsilon1 = qacc[dof['input']]
            values = {
                't': t, 'phi1': data.qpos[model.jnt_qposadr[model.joint('input').id]],
                'omega1': data.qvel[dof['input']], 'epsilon1': epsilon1,
                'torque1': data.ctrl[0] - INPUT_INERTIA * epsilon1,
                'alpha': NOMINAL + data.qpos[model.jnt_qposadr[model.joint('housing').id]],
                'alpha_rate': data.qvel[dof['housing']],
                'alpha_acceleration': qacc[dof['housing']],
                'output_angle': data.qpos[model.jnt_qposadr[model.joint('output').id]],
                'output_speed': data.qvel[dof['output']],
                'quaternion': np.array([x, y, z, w]), 'body_rate': rate[:3].copy(),
                'output_torque': float(np.cross(
                    anchor, force) @ data.xaxis[model.joint('output').id]),
                'output_shaft_moment': on_output, 'input_shaft_moment': -input_yoke,
                'connect_error': np.linalg.norm(
                    data.efc_pos[data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY])
                / PIN_RADIUS,
            }
            for key, value in values.items():
                samples.setdefault(key, []).append(np.copy(value))
        if step < steps:
            mujoco.mj_step(model, data)
    return {key: np.array(value) for key, value in samples.items()}


def compare(samples, debug=False):
    """Return {quantity: max |model - simulation| / max |simulation|} for a simulation."""
    joint = CardanJoint(NOMINAL, 0.0, CROSS_INERTIA)
    solution = joint.solve(samples['phi1'], samples['omega1'], samples['epsilon1'],
                           samples['torque1'], shaft_angle=samples['alpha'],
                           shaft_angle_rate=samples['alpha_rate'],
                           shaft_angle_acceleration=samples['alpha_acceleration'])
    quaternion = solution.cross_quaternion
    sign = np.sign(np.sum(quaternion * samples['quaternion'], axis=-1, keepdims=True))
    pairs = {
        'quaternion': (quaternion * sign, samples['quaternion']),
        'output_angle': (solution.output_angle, samples['output_angle']),
        'output_speed': (solution.output_speed, samples['output_speed']),
        'body_rate': (solution.body_rate, samples['body_rate']),
        'output_torque': (solution.output_torque, samples['output_torque']),
        'output_shaft_moment': (solution.output_shaft_moment, samples['output_shaft_moment']),
        'input_shaft_moment': (solution.input_shaft_moment, samples['input_shaft_moment']),
    }
    errors = {name: float(np.max(np.abs(model - simulated)) / np.max(np.abs(simulated)))
              for name, (model, simulated) in pairs.items()}
    # What the fixed-angle formulas at alpha(t) would give: the size of the bend's terms.
    frozen = joint.solve(samples['phi1'], samples['omega1'], samples['epsilon1'],
                         samples['torque1'], shaft_angle=samples['alpha'])
    errors['frozen_output_torque'] = float(
        np.max(np.abs(frozen.output_torque - samples['output_torque']))
        / np.max(np.abs(samples['output_torque'])))
    errors['connect_error'] = float(np.max(samples['connect_error']))
    if debug:
        for name, (model, simulated) in pairs.items():
            print(name, np.asarray(model)[:3].tolist(), np.asarray(simulated)[:3].tolist())
    return errors


def main(argv=None):
    """Simulate, compare, print the errors."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--duration', type=float, default=20.0, help='simulated seconds')
    parser.add_argument('--debug', action='store_true', help='print the first samples')
    args = parser.parse_args(argv)
    samples = simulate(args.duration)
    for name, error in compare(samples, args.debug).items():
        print(f'{name}: {error:.2e}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
