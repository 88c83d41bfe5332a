# Link profile between the world side and the NUC side (graph/link.py; docs/hosts.md). ASSUMPTION: a good
# 802.11ac link in a flight arena (a few ms one way, some jitter, rare losses).
name: wifi
description: "good Wi-Fi in the arena"
latency_ms: 3.0
jitter_ms: 1.5
loss_percent: 0.5
bandwidth_mbit: 50.0
