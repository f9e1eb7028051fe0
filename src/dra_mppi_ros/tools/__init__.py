"""Set-up tooling. :mod:`.system_packages` runs with the bare system interpreter before any virtual
environment exists, so it imports the standard library only; :mod:`.check_setup` runs in the set-up
environment and imports numpy, torch, rospy and the generated messages to report on them;
:mod:`.write_configs` writes the default files of ``config/`` from their schemas (:mod:`.config_files` lists
them; it names every layer's schema, the campaign app's included)."""
