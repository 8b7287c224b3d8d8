"""Command line, graph launcher and trial tools of the hexabio rig."""
