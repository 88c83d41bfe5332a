# Link profile between the world side and the NUC side (graph/link.py; docs/hosts.md). ASSUMPTION: a switched
# gigabit Ethernet between two computers in one room.
name: wired
description: "gigabit Ethernet, one switch"
latency_ms: 0.2        # one way
jitter_ms: 0.05        # standard deviation of the one-way delay
loss_percent: 0.0
bandwidth_mbit: 1000.0
