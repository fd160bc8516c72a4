from synergysim.cli import main

main()
