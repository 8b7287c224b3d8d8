"""The studies' ``hexabio`` subcommands: {name: ('module:function', help)}.

hexabio_bringup's CLI finds this table through the ``hexabio.commands`` entry point (this
package's setup.py), so the CLI below names no module above it. Light on purpose: nothing
is imported until a subcommand runs.
"""

COMMANDS = {
    'stiffness': ('hexabio_studies.stiffness_report:main',
                  'stiffness report of a rig over its workspace'),
    'preload': ('hexabio_studies.preload_analysis:main',
                'preload efficiency over the workspace and the thesis load cases'),
    'preload-trials': ('hexabio_studies.preload_trials:main',
                       'Table 3.5: dead-mass against active preload on the six protocols'),
    'load-trials': ('hexabio_studies.load_table:main',
                    'Table 4.3: the six unconstrained tests, adaptive vs baselines'),
    'load-robustness': ('hexabio_studies.load_robustness:robustness_main',
                        'the robustness benchmark: load tests on random specimens of each '
                        'class, adaptive vs baselines'),
    'wrist-data': ('hexabio_studies.wrist_trials:data_main',
                   'write the synthetic wrist data set: subjects hammering, cadavers'),
    'wrist-study': ('hexabio_studies.wrist_trials:study_main',
                    'Table 5.2, Figs 5.5-5.10: in-vivo wrist motion replayed on cadavers'),
    'spec': ('hexabio_studies.spec:main',
             "Tables 6.1, 6.2, Fig 6.2: a rig file's specification sheet"),
    'study': ('hexabio_studies.study:main',
              "the thesis's applications (ch. 6.3): bone-graft, disc-cycles, tibial-tray"),
}
