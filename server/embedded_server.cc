#include "server/embedded_server.h"

#include "absl/strings/str_cat.h"

namespace tif::server {

EmbeddedServer::EmbeddedServer() {
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&grpc_);
  server_ = builder.BuildAndStart();
  address_ = absl::StrCat("127.0.0.1:", port);
}

EmbeddedServer::~EmbeddedServer() {
  if (server_) server_->Shutdown();
}

}  // namespace tif::server
