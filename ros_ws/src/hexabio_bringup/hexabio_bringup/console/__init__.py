"""The operator console (thesis ch. 6, Fig 6.3): a local web page served by the console node.

``live`` holds the decimated live series (pure), ``trials`` starts trials as the ordinary CLI
commands and lists their reports (pure), ``server`` is the HTTP app on the stdlib; the node
(hexabio_bringup.nodes.console_node) subscribes to the graph and publishes the ABORT.
"""
