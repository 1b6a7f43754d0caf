from fitmatch.cli import main

main()
