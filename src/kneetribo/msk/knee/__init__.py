"""The implant knee of stage 1: DM.osim's leg solved with its muscles (see the modules)."""
