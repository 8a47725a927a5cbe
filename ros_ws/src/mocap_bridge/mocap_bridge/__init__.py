"""A.R.T. DTrack2 motion capture into ROS 2 (parser, sources, node, sender, bag converter)."""
