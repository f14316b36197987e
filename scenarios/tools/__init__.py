"""The shared command-line and Ray tools, below the world: argument parsing and error lines
(cliutil), a run folder's life cycle (runfolder), Ray sessions and tasks (rayutil)."""
