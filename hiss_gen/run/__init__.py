"""Job planning and execution: seeds, one scene per job, the render loop, resume."""
