# Start-up handshake of the graph (every node), ROS 2 parameter file.
# Discovery is asymmetric: a subscription can list a publisher that has not matched it yet, and a
# reliable, volatile publisher sends only to subscriptions it has matched. Nodes therefore check their
# own publishers' matched subscriptions, announce themselves on /graph/ready (transient local), and
# the plant's first tick waits for the announcements it is told to await.
/**:
  ros__parameters:
    graph:
      await_readers: ""                # e.g. "recorder" (scripts/run.sh sets it): every topic this node
                                       # publishes must be matched by that node's subscription.
      peers: ""                        # e.g. "plant,estimator,controller,allocator,trajectory": the
                                       # consumers among them of each topic a node publishes must have
                                       # matched it before the node announces itself (nodes/topics.py CONSUMERS).
      await_topic_readers: ""          # e.g. "run_listener@/nuc/reference": that node must have matched
                                       # this node's publisher of that topic (graph/run.py sets it for its
                                       # listener, which needs every message of a few topics).
      recorder_feeds: ""               # e.g. "viz" (graph/run.py sets it when the visualisation runs in the
                                       # recorder's process): those consumers take what the recorder takes.
      recorder_mates: ""               # e.g. "estimator,controller,allocator,trajectory" (graph/run.py sets
                                       # it when the recorder runs in the NUC process): it records what they
                                       # take, so a subscription of theirs on a topic counts as its own.
      await_ready: ""                  # plant only: e.g. "recorder,estimator,controller,allocator,trajectory".
      outside_announce_timeout: 30.0   # s: an outside node (scripts/run.sh --node) that has not announced
                                       # itself by then stops the run (docs/contract.md).
