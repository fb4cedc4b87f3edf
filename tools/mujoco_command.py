# SPDX-License-Identifier: Apache-2.0
"""
A servoed motor through a Cardan joint in MuJoCo: uniform motor vs the converted command.

The joint is ``tools/mujoco_moving_bend.py``'s closed loop (input hinge, cross hinge, housing
hinge servoed to alpha(t), output hinge, a ``connect`` equality that closes the loop: no
formula of the model in the simulation), here at a = 30 deg. The output shaft carries its
inertia and a damper (the load). The input is driven by a motor whose torque is a PD servo with
feed-forward::

    tau = kp (phi1_ref - phi1) + kv (omega1_ref - omega1) + J_in epsilon1_ref + T1_ref

following either the motor turning uniformly (``phi1_ref = omega t``, ``T1_ref`` the load's
mean torque) or ``ujoint_ros.command.input_trajectory`` of a uniform output speed ``omega``
(quintic points, interpolated as joint_trajectory_controller does; ``T1_ref`` the trajectory's
converted efforts, the load's torque ``c omega`` through the inverse, linearly interpolated).
The output speed (the output hinge's, relative to the housing) is compared: its peak-to-peak
swing over its mean, after the start.

With a moving bend (30 +- 10 deg at 0.7 Hz) the conversion takes the planned bend alpha(t); the
housing's servo is given its target's rate and acceleration as feed-forward, so that it follows
the plan.

``python tools/mujoco_command.py --duration 6 --plot doc/command_mujoco.png`` prints the swings
(and writes the figure).
"""

import argparse
import importlib.util
import math
from pathlib import Path
import sys

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ujoint_ros.command import evaluate, input_trajectory, trajectory  # noqa: E402
from ujoint_ros.model import CardanJoint  # noqa: E402

_SPEC = importlib.util.spec_from_file_location(
    'mujoco_moving_bend_for_command', Path(__file__).resolve().parent / 'mujoco_moving_bend.py')
bend_tool = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bend_tool)
#: The joint of the issue: a = 30 deg (this module's own copy of the bend tool is changed).
NOMINAL = bend_tool.NOMINAL = math.radians(30.0)
SWING, FREQUENCY = math.radians(10.0), 0.7
#: The output's speed (rad/s): one turn a second.
OUTPUT_SPEED = 2.0 * math.pi
#: The input servo's gains: kp (N*m/rad), kv (N*m*s/rad).
KP, KV = 200.0, 4.0
#: The housing's position servo in the bend tool's model (kp N*m/rad, kv N*m*s/rad) and the
#: housing's inertia about its hinge (kg*m^2), for the feed-forward of its target.
HOUSING_KP, HOUSING_KV, HOUSING_INERTIA = 2000.0, 100.0, 0.05
#: Seconds at the start left out of the swing (the servo settles).
SETTLE = 1.0
#: Tolerance (rad) of the converted trajectory.
TOLERANCE = 1e-6
#: Time step (s). The bend tool's 1e-4 s loses energy here (the cross, heavier than the
#: shafts, turns at up to 8 rad/s against the soft connect): with the feed-forward alone, the
#: kinetic energy fell to 40 % of the work done in 0.1 s; at 2e-5 s it holds to 0.5 %.
TIMESTEP = 2e-5


def bend(t, moving):
    """Return alpha, alpha-dot and alpha-double-dot of the planned bend at times ``t`` (s)."""
    t = np.asarray(t, dtype=float)
    if not moving:
        zero = np.zeros_like(t)
        return zero + NOMINAL, zero, zero
    w = 2.0 * math.pi * FREQUENCY
    return (NOMINAL + SWING * np.sin(w * t), SWING * w * np.cos(w * t),
            -SWING * w * w * np.sin(w * t))


def references(duration, converted, moving):
    """
    Return the motor's reference at every step: phi1, omega1, epsilon1, T1 (arrays).

    ``converted``: the input trajectory of a uniform output speed; else the motor turning
    uniformly at the output's mean speed.
    """
    t = np.arange(int(round(duration / TIMESTEP)) + 1) * TIMESTEP
    load = bend_tool.OUTPUT_DAMPING * OUTPUT_SPEED   # the damper's torque at the wanted speed
    if not converted:
        zero = np.zeros_like(t)
        return OUTPUT_SPEED * t, zero + OUTPUT_SPEED, zero, zero + load
    joint = CardanJoint(NOMINAL, 0.0, bend_tool.CROSS_INERTIA)
    times = np.linspace(0.0, duration, int(duration * 4) + 1)
    output = trajectory(times, OUTPUT_SPEED * times, np.full_like(times, OUTPUT_SPEED),
                        np.zeros_like(times), np.full_like(times, load))
    plan, _, error = input_trajectory(joint, output, TOLERANCE,
                                      bend=(lambda s: bend(s, True)) if moving else None)
    phi1, omega1, epsilon1 = evaluate(plan, t)
    return phi1, omega1, epsilon1, np.interp(t, plan.times, plan.efforts)


def simulate(duration, converted, moving):
    """Run the servoed joint; return (t, output speed) sampled at every step."""
    xml = bend_tool.model_xml()
    assert f'kp="{HOUSING_KP:g}" kv="{HOUSING_KV:g}"' in xml, 'the housing servo has changed'
    model = mujoco.MjModel.from_xml_string(xml)
    model.opt.timestep = TIMESTEP
    data = mujoco.MjData(model)
    dof = {name: model.jnt_dofadr[model.joint(name).id] for name in
           ('input', 'cross', 'housing', 'output')}
    qpos_input = model.jnt_qposadr[model.joint('input').id]
    phi1_ref, omega1_ref, epsilon1_ref, torque_ref = references(duration, converted, moving)
    alpha, alpha_rate, alpha_acceleration = bend(
        np.arange(phi1_ref.size) * TIMESTEP, moving)
    # Start on the reference: theta = 0, f = cos a, the cross's roll rate -alpha-dot.
    data.qvel[dof['input']] = omega1_ref[0]
    data.qvel[dof['housing']] = alpha_rate[0]
    data.qvel[dof['cross']] = -alpha_rate[0]
    data.qvel[dof['output']] = omega1_ref[0] * math.cos(NOMINAL)
    speeds = np.empty(phi1_ref.size)
    for step in range(phi1_ref.size):
        error = phi1_ref[step] - data.qpos[qpos_input]
        rate_error = omega1_ref[step] - data.qvel[dof['input']]
        data.ctrl[0] = (KP * error + KV * rate_error
                        + bend_tool.INPUT_INERTIA * epsilon1_ref[step] + torque_ref[step])
        # The housing's position servo, its target's rate and acceleration fed forward.
        data.ctrl[1] = (alpha[step] - NOMINAL + HOUSING_KV / HOUSING_KP * alpha_rate[step]
                        + HOUSING_INERTIA / HOUSING_KP * alpha_acceleration[step])
        mujoco.mj_step(model, data)
        speeds[step] = data.qvel[dof['output']]
    return np.arange(1, phi1_ref.size + 1) * TIMESTEP, speeds


def swing(t, speed):
    """Return the output speed's peak-to-peak swing over its mean, after :data:`SETTLE`."""
    settled = speed[t >= SETTLE]
    return float((settled.max() - settled.min()) / settled.mean())


def run(duration):
    """Return {(bend, command): (t, speed, swing)} for the four runs."""
    results = {}
    for moving in (False, True):
        for converted in (False, True):
            t, speed = simulate(duration, converted, moving)
            results[('moving' if moving else 'fixed',
                     'converted' if converted else 'uniform')] = (t, speed, swing(t, speed))
    return results


def plot(results, path):
    """Draw the output speed of the four runs into ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figure, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for axis, bend_name in zip(axes, ('fixed', 'moving')):
        for command, style in (('uniform', '-'), ('converted', '-')):
            t, speed, value = results[(bend_name, command)]
            axis.plot(t, speed / OUTPUT_SPEED, style,
                      label=f'motor {command}: swing {100 * value:.3g} % p-p')
        axis.set_ylabel('omega2 / omega')
        title = ('a = 30 deg' if bend_name == 'fixed'
                 else 'a = 30 +- 10 deg at 0.7 Hz')
        axis.set_title(f'MuJoCo, servoed motor (kp {KP:g} N*m/rad, kv {KV:g} N*m*s/rad), '
                       f'{title}')
        axis.legend(loc='upper right')
        axis.grid(True, alpha=0.3)
    axes[-1].set_xlabel('t (s)')
    figure.tight_layout()
    figure.savefig(path, dpi=80)


def main(argv=None):
    """Simulate the four runs; print the swings; optionally plot them."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--duration', type=float, default=6.0, help='simulated seconds')
    parser.add_argument('--plot', type=Path, help='write the output speeds to this PNG')
    args = parser.parse_args(argv)
    if args.duration <= SETTLE:
        parser.error(f'--duration must exceed the {SETTLE} s the servo settles in')
    results = run(args.duration)
    print(f'servo: kp {KP:g} N*m/rad, kv {KV:g} N*m*s/rad, feed-forward J_in epsilon1 + T1; '
          f'output speed {OUTPUT_SPEED:.6g} rad/s; swing after {SETTLE:g} s')
    for (bend_name, command), (_, _, value) in results.items():
        print(f'{bend_name} bend, motor {command}: output speed swing {100 * value:.4f} % p-p')
    if args.plot is not None:
        plot(results, args.plot)
        print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
