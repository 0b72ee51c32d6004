"""
The rclpy-free core of MOSTS (Kim, Park & Park, IJRR 2002).

S-CVT physics, the plant model, the shift control law, mission planning, the pivot
sequencer, energy integration and the graph contract. Every node, the batch mode and the
analysis import it; it imports no rclpy.
"""
