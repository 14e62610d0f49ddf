"""Shared pieces of tdpa-cloud: packets, TDPA ports, configuration, errors and run logs.

Imports no node: ``robot_node`` and ``cloud_node`` meet only through these types and packets.
"""
