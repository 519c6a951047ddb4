"""Config files and study folders: the one TOML validator (:mod:`.schema`) and the sections that
scenario and Monte Carlo files share (:mod:`.sections`), the shipped configs (:mod:`.catalog`),
scenario files (:mod:`.loader`, into the objects of :mod:`.objects`), running them
(:mod:`.running`), and writing study folders atomically (:mod:`.writing`, :mod:`.folder`,
:mod:`.tomlwrite`). :mod:`gimbal_rs.scenario` gathers the public names.
"""
