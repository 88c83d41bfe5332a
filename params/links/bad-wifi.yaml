# Link profile between the world side and the NUC side (graph/link.py; docs/hosts.md). ASSUMPTION: a congested
# Wi-Fi far from its access point (tens of ms, heavy jitter, several percent lost).
name: bad-wifi
description: "congested Wi-Fi at the edge of its range"
latency_ms: 15.0
jitter_ms: 10.0
loss_percent: 5.0
bandwidth_mbit: 5.0
