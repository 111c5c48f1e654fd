"""The boat in waves beside a pier: wave models, 6-DOF dynamics, closed-loop runs and scenarios."""
