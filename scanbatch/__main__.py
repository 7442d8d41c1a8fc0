from scanbatch.cli import main

main()
