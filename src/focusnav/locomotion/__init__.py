"""Walking on a CPU: a pretrained G1 locomotion prior (``prior``) and the privileged
pilot that drives it towards the goal (``pilot``)."""
