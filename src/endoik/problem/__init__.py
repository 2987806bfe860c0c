"""The problem: the model, the basis of controls, the task, the robot and the frozen Problem."""
