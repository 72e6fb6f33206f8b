"""The clutter scene with a Franka Panda pushing through it (the arm from gymnasium-robotics, IK by mink)."""
