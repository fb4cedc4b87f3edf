# SPDX-License-Identifier: Apache-2.0
"""Cardan (Hooke, universal) joint model and ROS 2 node."""
