"""Starting, watching and stopping a graph of nodes: node processes, or several nodes in one process."""
