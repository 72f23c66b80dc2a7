"""Robot files bundled with projik (installed as ``projik.robots``)."""
