"""The pure core of viscover: every algorithm, on numpy arrays; never imports rclpy."""
