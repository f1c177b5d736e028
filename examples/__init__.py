"""Example plug-in control laws and an example controller node (docs/write_a_controller.md)."""
